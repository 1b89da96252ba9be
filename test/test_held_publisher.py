"""HeldPublisher: a new topic's first messages wait for their consumer, then go in order."""

from types import SimpleNamespace

from bellshadow_ros.nodes.common.held import HeldPublisher


class FakePub:
    topic_name = "/links/x/counts"

    def __init__(self):
        self.sent, self.matched = [], 0

    def publish(self, m):
        self.sent.append(m)

    def get_subscription_count(self):
        return self.matched


class FakeNode:
    def __init__(self):
        self.readers, self.warnings = [], []

    def get_subscriptions_info_by_topic(self, topic):
        return [SimpleNamespace(node_namespace="/", node_name=n) for n in self.readers]

    def get_logger(self):
        return SimpleNamespace(warning=self.warnings.append)


def test_messages_wait_for_the_consumer_then_go_in_order():
    node, pub, now = FakeNode(), FakePub(), [0.0]
    held = HeldPublisher(node, pub, "/bell_test", 2.0, clock=lambda: now[0])
    held.publish(1)
    node.readers = ["rerun_recorder"]          # another reader alone does not end the wait
    pub.matched = 1
    held.publish(2)
    assert pub.sent == [] and held.holding
    node.readers.append("bell_test")          # seen in the graph, not yet matched
    held.poll()
    assert pub.sent == []
    pub.matched = 2
    now[0] = 0.5
    held.poll()
    held.publish(3)
    assert pub.sent == [1, 2, 3] and not held.holding and not node.warnings


def test_after_the_wait_what_is_held_goes_to_the_readers_there_are():
    node, pub, now = FakeNode(), FakePub(), [0.0]
    held = HeldPublisher(node, pub, "/bell_test", 2.0, clock=lambda: now[0])
    held.publish("a")
    now[0] = 2.5
    held.publish("b")
    assert pub.sent == ["a", "b"] and not held.holding
    assert node.warnings and "no /bell_test read it after 2 s" in node.warnings[0]


def test_a_full_hold_is_sent():
    node, pub = FakeNode(), FakePub()
    held = HeldPublisher(node, pub, "/bell_test", 60.0, max_held=3, clock=lambda: 0.0)
    for m in range(5):
        held.publish(m)
    assert pub.sent == [0, 1, 2, 3, 4]
