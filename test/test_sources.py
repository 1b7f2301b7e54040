"""Binding an input to the node the handshake names when the graph does not name a publisher's
node (its participant's node list lost or late under load): by the DDS participant of the
expected node's named endpoints. A graph as rclpy reports it, without DDS."""
from __future__ import annotations

from types import SimpleNamespace

from antislip_ros.nodes.sources import UNKNOWN_NODE, ForeignLog, Source

PLANT, STRANGER = bytes(range(12)), bytes(range(100, 112))


def _endpoint(participant: bytes, entity: int, node: str):
    return SimpleNamespace(endpoint_gid=participant + bytes([0, 0, 1, entity]),
                           node_name=node, node_namespace="/")


class _Graph:
    """A node's view of the graph: ``topics`` maps a topic to its publishers."""

    def __init__(self, topics: dict):
        self.topics = topics

    def get_publishers_info_by_topic(self, topic):
        return self.topics.get(topic, [])

    def get_publisher_names_and_types_by_node(self, name, namespace):
        found = [(t, ["x"]) for t, infos in self.topics.items()
                 if any(e.node_name == name for e in infos)]
        if not found:
            raise RuntimeError(f"node {namespace}{name} not found")
        return found

    def get_logger(self):
        return SimpleNamespace(warning=lambda *a, **k: None, info=lambda *a, **k: None)


def _source(graph):
    return Source(graph, "/run/end", ForeignLog(), "/plant")


def test_an_unnamed_publisher_of_the_expected_nodes_participant_is_bound():
    end = _endpoint(PLANT, 9, UNKNOWN_NODE)
    graph = _Graph({"/run/end": [end], "/wheelsets/slip": [_endpoint(PLANT, 3, "plant")]})
    source = _source(graph)
    assert source.bind_expected() and source.bound == bytes(end.endpoint_gid)


def test_an_unnamed_stranger_is_not_bound_nor_accepted_beside_the_expected_node():
    stranger = _endpoint(STRANGER, 9, UNKNOWN_NODE)
    graph = _Graph({"/run/end": [stranger, _endpoint(PLANT, 9, UNKNOWN_NODE)],
                    "/wheelsets/slip": [_endpoint(PLANT, 3, "plant")]})
    source = _source(graph)
    assert source.bind_expected()
    assert not source.accept({"publisher_gid": {"data": bytes(stranger.endpoint_gid)}})
    assert source.foreign == 1


def test_without_a_named_endpoint_of_the_expected_node_nothing_binds_early():
    graph = _Graph({"/run/end": [_endpoint(PLANT, 9, UNKNOWN_NODE)]})
    assert not _source(graph).bind_expected()
