"""Thin entry point: boot the receiver sub's board layer and run its loop."""
from rx_board import Board

Board().run()
