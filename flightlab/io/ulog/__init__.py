"""PX4 ULog: the reader (pyulog) and the vectorised writer."""
