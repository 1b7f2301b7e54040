"""Binding an input to the node the handshake names: when the graph does not name a publisher's
node (its participant's node list lost or late under load), by the DDS participant of the
expected node's named endpoints; when two graphs in one namespace each have that node, by the run
identity of the messages. A graph as rclpy reports it, without DDS."""
from __future__ import annotations

from types import SimpleNamespace

from antislip_ros.nodes.sources import UNKNOWN_NODE, ForeignLog, Source

PLANT, STRANGER = bytes(range(12)), bytes(range(100, 112))
OTHER_PLANT = bytes(range(50, 62))
"""The participant of another graph's plant, in the same namespace."""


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


def _gid(endpoint) -> dict:
    return {"publisher_gid": {"data": bytes(endpoint.endpoint_gid)}}


def _slip(graph):
    """A controller's /wheelsets/slip of the run "mine"; a message is its run identity."""
    return Source(graph, "/wheelsets/slip", ForeignLog(), "/plant", run_of=lambda msg: msg,
                  run_id="mine")


def test_a_binding_to_another_graphs_plant_gives_way_to_a_message_of_this_run():
    other, own = _endpoint(OTHER_PLANT, 3, "plant"), _endpoint(PLANT, 3, "plant")
    graph = _Graph({"/wheelsets/slip": [other]})
    source = _slip(graph)
    assert source.bind_expected() and source.bound == bytes(other.endpoint_gid)
    graph.topics["/wheelsets/slip"] = [other, own]
    assert not source.accept(_gid(own), "theirs")  # not of this run: no reason to rebind
    assert source.accept(_gid(own), "mine") and source.bound == bytes(own.endpoint_gid)
    assert not source.accept(_gid(other), "mine") and source.foreign == 2


def test_once_its_plant_has_spoken_a_look_alike_with_the_run_id_stays_foreign():
    own, forger = _endpoint(PLANT, 3, "plant"), _endpoint(STRANGER, 3, "plant")
    graph = _Graph({"/wheelsets/slip": [own]})
    source = _slip(graph)
    assert source.bind_expected() and source.accept(_gid(own), "mine") and source.confirmed
    graph.topics["/wheelsets/slip"] = [own, forger]
    assert not source.accept(_gid(forger), "mine")
    assert source.bound == bytes(own.endpoint_gid) and source.foreign == 1


def test_a_publisher_of_another_node_does_not_take_over_with_the_run_id():
    other, stranger = _endpoint(OTHER_PLANT, 3, "plant"), _endpoint(STRANGER, 3, "forger")
    graph = _Graph({"/wheelsets/slip": [other, stranger]})
    source = _slip(graph)
    source.bound = bytes(other.endpoint_gid)
    assert not source.accept(_gid(stranger), "mine") and source.bound == bytes(other.endpoint_gid)
