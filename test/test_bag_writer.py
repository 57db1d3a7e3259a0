"""Tests of deepc_avoidance.bag.writer: bags appear only when complete."""

from bag_helpers import input_records, odometry_msg, write_mcap_dir
from deepc_avoidance import bag as B
import pytest


def test_writer_is_atomic_and_never_overwrites(tmp_path):
    target = tmp_path / 'out'
    with pytest.raises(RuntimeError):
        with B.BagWriter(target) as writer:
            writer.write('/odom', odometry_msg(0, 0.0, 0.0, 0.0), 0)
            raise RuntimeError('failure half-way')
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary directory left behind
    write_mcap_dir(target, input_records(n_odom=2))
    assert (target / 'metadata.yaml').is_file() and (target / 'out.mcap').is_file()
    with pytest.raises(B.BagWriteError, match='exists already'):
        B.BagWriter(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out']
