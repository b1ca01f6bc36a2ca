"""Thin entry point: boot the rig controller board layer and run the control loop."""
from rc_board import Board

Board().run()
