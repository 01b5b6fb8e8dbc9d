"""The throughput records: one per processor model, and which one each reader takes."""
import json

import pytest

from ddpg.experiments import throughput


def _device(model, platform="cpu"):
    if platform == "cpu":
        return {"platform": "cpu", "device_kind": "cpu", "cpu": model, "cpu_count": "2"}
    return {"platform": platform, "device_kind": model, "cpu": "host"}


@pytest.fixture
def recorded(tmp_path, monkeypatch):
    monkeypatch.setattr(throughput, "RESULTS", tmp_path)

    def write(model, fast, finished, platform="cpu"):
        device = _device(model, platform)
        record = {"device": device, "finished": finished,
                  "figures_steps_per_s": {"fast_path_1_seed": fast / 2,
                                          "fast_path_10_seeds": fast}}
        throughput.record_path(device).write_text(json.dumps(record))

    return write


def test_each_processor_model_keeps_its_own_record():
    intel, amd = _device("Intel(R) Xeon(R) Processor"), _device("AMD EPYC")
    assert throughput.record_path(intel).name == "throughput_cpu_intel-r-xeon-r-processor.json"
    assert throughput.record_path(amd).name == "throughput_cpu_amd-epyc.json"
    assert throughput.record_path(_device("NVIDIA H100", "gpu")).name == "throughput_gpu_nvidia-h100.json"


def test_a_reader_gets_its_models_record_else_the_slowest_and_the_book_the_newest(recorded, tmp_path):
    recorded("fast cpu", 1000.0, "2026-01-02")
    recorded("slow cpu", 300.0, "2026-01-03")
    recorded("NVIDIA H100", 9000.0, "2026-01-04", platform="gpu")
    (tmp_path / "throughput_cpu_damaged.json").write_text("{not json")
    assert len(throughput.records()) == 3  # the damaged one is left out
    assert throughput.record("cpu", "fast cpu")["finished"] == "2026-01-02"
    # A processor never benchmarked is estimated at the slowest one's figures, not the best.
    never = throughput.record("cpu", "new cpu")
    assert throughput.best_fast_path_rate(never) == 300.0
    assert throughput.learning_rate(never, 1) == 150.0 and throughput.learning_rate(never, 4) == 300.0
    assert throughput.record("cpu")["finished"] == "2026-01-03"  # no model named: the newest
    assert throughput.best_fast_path_rate(throughput.fastest("cpu")) == 1000.0
    assert throughput.record("tpu") is None and throughput.fastest("tpu") is None
    # A new run on one model replaces its own record only.
    recorded("slow cpu", 350.0, "2026-02-01")
    assert throughput.best_fast_path_rate(throughput.record("cpu", "slow cpu")) == 350.0
    assert throughput.best_fast_path_rate(throughput.record("cpu", "fast cpu")) == 1000.0
