"""arm_mj.run.machine: what a run records of where it computed."""
import torch

from arm_mj.run import machine


def test_mkl_settings_that_change_its_kernels_are_recorded_where_set(monkeypatch):
    monkeypatch.delenv("MKL_CBWR", raising=False)
    monkeypatch.delenv("MKL_ENABLE_INSTRUCTIONS", raising=False)
    plain = machine.describe(torch.device("cpu"))
    assert "mkl_cbwr" not in plain and "mkl_enable_instructions" not in plain
    monkeypatch.setenv("MKL_ENABLE_INSTRUCTIONS", "AVX2")
    pinned = machine.describe(torch.device("cpu"))
    assert pinned == {**plain, "mkl_enable_instructions": "AVX2"}
    assert machine.differences(plain, pinned) == ["mkl_enable_instructions"]


def test_the_cpu_model_is_the_one_proc_cpuinfo_names():
    try:
        text = open("/proc/cpuinfo").read()
    except OSError:
        text = ""
    names = [line.partition(":")[2].strip() for line in text.splitlines() if line.startswith("model name")]
    name = machine.cpu_model()
    assert name and (not names or name == names[0])


def test_a_checkpoint_from_before_runs_recorded_their_machine_differs_in_nothing():
    now = {"device": "cpu", "cpu": "X", "torch": "2.13.0"}
    assert machine.differences(None, now) == [] and machine.differences({}, now) == []
    assert machine.differences({"device": "cpu", "cpu": "Y", "torch": "2.13.0"}, now) == ["cpu"]
    assert machine.differences({"device": "cpu", "cpu": "X"}, now) == ["torch"]  # a field one side lacks differs
