"""Dispatch: which free vehicle serves which waiting request."""

from codrive_cli.dispatch.base import Decision, DispatchContext, Dispatcher, WorldView, invalid_pairs_reason
from codrive_cli.dispatch.registry import known_dispatchers, make_dispatcher, register

__all__ = ["Decision", "DispatchContext", "Dispatcher", "WorldView", "invalid_pairs_reason",
           "known_dispatchers", "make_dispatcher", "register"]
