"""Thin entry point: boot the transmitter sub's board layer and run its loop."""
from tx_board import Board

Board().run()
