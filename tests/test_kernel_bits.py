"""benchmarks.probes.kernel_bits: the digests that tell whether two machines compute the learner alike."""
import re

from benchmarks.probes import kernel_bits


def test_the_digests_are_the_same_twice_on_one_machine_and_name_the_update():
    first, second = kernel_bits.digests(), kernel_bits.digests()
    assert first == second
    capability, actor, tanh, agree = first
    assert capability and re.fullmatch(r"[0-9a-f]{16}", actor) and re.fullmatch(r"[0-9a-f]{16}", tanh)
    assert actor != tanh
    assert agree in ("yes", "no")


def test_the_actor_digest_is_of_the_trained_weights(monkeypatch):
    trained = kernel_bits.digests()[1]
    monkeypatch.setattr(kernel_bits, "UPDATES", 0)
    assert kernel_bits.digests()[1] != trained
