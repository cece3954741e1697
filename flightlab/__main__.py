from flightlab.cli import run

run()
