"""training/tfevents.py: TensorBoard's event files written by hand, read back with their CRCs, and
the run's log rows in them; TensorBoard's own reader agrees where it is installed."""

import csv
import struct

import pytest

from snntd3_jax.training import tfevents
from snntd3_jax.training.run_dir import run_training
from tests.helpers import tiny_config


def test_crc32c_and_the_masked_crc_of_tfrecord():
    assert tfevents.crc32c(b"123456789") == 0xE3069283  # the standard check value of CRC-32C
    assert tfevents.crc32c(b"") == 0
    crc = tfevents.crc32c(b"abc")
    assert tfevents.masked_crc(b"abc") == ((crc >> 15 | crc << 17) + 0xA282EAD8) & 0xFFFFFFFF


def test_an_event_encodes_as_protobuf_does():
    # Event{wall_time: 1.5, step: 300, summary{value{tag: "q", simple_value: 2.0}}}, encoded by hand
    value = b"\x0a\x01q" + b"\x15" + struct.pack("<f", 2.0)
    want = b"\x09" + struct.pack("<d", 1.5) + b"\x10\xac\x02" + b"\x2a" + bytes([len(value) + 2]) + b"\x0a" + bytes([len(value)]) + value
    assert tfevents.event(1.5, 300, scalar=("q", 2.0)) == want
    assert tfevents.event(0.0, file_version=b"brain.Event:2")[9:] == b"\x1a\x0dbrain.Event:2"
    assert tfevents._varint(-1) == b"\xff" * 9 + b"\x01"  # int64 -1: ten bytes


def test_scalars_round_trip_and_a_damaged_file_says_where(tmp_path):
    writer = tfevents.EventWriter(tmp_path / "tb")
    for step in range(5):
        writer.add_scalar("held_rate", step / 10, step * 1024)
        writer.add_scalar("critic_loss", 1e3 / (step + 1), step * 1024)
    writer.close()
    [path] = (tmp_path / "tb").glob("events.out.tfevents.*")
    got = tfevents.read_scalars(path)
    assert [(t, s) for t, s, _ in got] == [(t, s * 1024) for s in range(5) for t in ("held_rate", "critic_loss")]
    assert [v for t, _, v in got if t == "held_rate"] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    data = bytearray(path.read_bytes())
    data[-6] ^= 0xFF  # a flipped byte in the last record's float
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="bad data CRC in the record at byte"):
        tfevents.read_scalars(path)
    path.write_bytes(bytes(data[:-20]))
    with pytest.raises(ValueError, match="cut short"):
        tfevents.records(path)


def test_tensorboards_own_reader_reads_the_file(tmp_path):
    loader = pytest.importorskip("tensorboard.backend.event_processing.event_file_loader")
    writer = tfevents.EventWriter(tmp_path)
    writer.add_scalar("eval_held_rate", 0.96, 8192)
    writer.close()
    [path] = tmp_path.glob("events.out.tfevents.*")
    events = list(loader.EventFileLoader(str(path)).Load())
    assert events[0].file_version == "brain.Event:2"
    value = events[1].summary.value[0]
    assert (events[1].step, value.tag) == (8192, "eval_held_rate")
    # TensorBoard's loader may hand a scalar as a tensor (its data-compat migration)
    assert (value.simple_value or value.tensor.float_val[0]) == pytest.approx(0.96)


def test_a_run_writes_every_log_row_to_tensorboard(tmp_path):
    config = tiny_config(eval_every=1, total_steps=16 + 4 * 4 * 2)
    run_training(config, tmp_path / "run", echo=lambda s: None)
    [path] = (tmp_path / "run" / "tensorboard").glob("events.out.tfevents.*")
    scalars = tfevents.read_scalars(path)
    with open(tmp_path / "run" / "log.csv") as f:
        rows = list(csv.DictReader(f))
    held = [(step, value) for tag, step, value in scalars if tag == "eval_held_rate"]
    assert [step for step, _ in held] == [int(r["env_steps"]) for r in rows]
    assert [value for _, value in held] == pytest.approx([float(r["eval_held_rate"]) for r in rows])
