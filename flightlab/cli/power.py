"""`flightlab power`: flights needed to detect an effect, from a study's observed variances."""
