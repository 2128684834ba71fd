"""Road networks: OpenDRIVE maps and a generated town as lane waypoint graphs, A* routes, smoothing.

    net = load_network("builtin:default")          # or a path to a CARLA .xodr file
    start, goal = net.spawn_nodes()[[0, 100]]
    route = net.route(net.node_xy[start], net.node_xy[goal], start_heading=net.node_heading[start])
"""

from codrive_cli.roads.loader import load_network
from codrive_cli.roads.network import Lane, MapError, RoadNetwork
from codrive_cli.roads.routing import Route, make_route

__all__ = ["Lane", "MapError", "RoadNetwork", "Route", "load_network", "make_route"]
