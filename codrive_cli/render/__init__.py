"""Bird's-eye-view rendering (OpenCV) of the fleet for the VLM agents."""

from codrive_cli.render.bev import View, decode_png, dispatch_view, encode_png, fit_view, grouping_view

__all__ = ["View", "decode_png", "dispatch_view", "encode_png", "fit_view", "grouping_view"]
