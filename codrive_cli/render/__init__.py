"""Bird's-eye-view rendering (OpenCV) of the fleet for the VLM agents."""

from codrive_cli.render.bev import (Rendered, View, decode_png, dispatch_view, encode_png, fit_view, grouping_view,
                                    render_dispatch, render_grouping)

__all__ = ["Rendered", "View", "decode_png", "dispatch_view", "encode_png", "fit_view", "grouping_view",
           "render_dispatch", "render_grouping"]
