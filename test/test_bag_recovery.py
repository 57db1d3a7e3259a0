"""
Damaged bags (bag/recovery.py): the shipped bags cut as a power loss cuts them, torn sqlite3.

A bag cut at a fraction of its size must give back at least 90 % of the messages written before
the cut, replay with the "recovered" exit status, and replay exactly as the intact bag does over
the recovered span.
"""

import shutil
import signal
import subprocess
import sys

from deepc_avoidance import bag as B
from deepc_avoidance.cli import replay as C
from deepc_avoidance.replay import replay, session_params
from deepc_avoidance.replay.params import parameters_from_yaml
import pytest
from replay_helpers import run_cli, shipped_bags
from rosbags.rosbag2 import StoragePlugin, Writer

CUTS = (0.5, 0.8, 0.99)


def messages_before(mcap_path, cut):
    """
    Return the number of messages the first ``cut`` bytes of an intact MCAP file hold.

    A message of a compressed chunk has no byte offset of its own: the chunk the cut falls in
    counts pro rata of its compressed bytes before the cut.
    """
    from mcap.reader import make_reader
    total = 0.0
    with open(mcap_path, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        for index in summary.chunk_indexes:
            n = sum(1 for _ in _chunk_messages(stream, index))
            data_at = index.chunk_start_offset + index.chunk_length - index.compressed_size
            share = (cut - data_at) / index.compressed_size
            total += n * min(1.0, max(0.0, share))
    return total


def _chunk_messages(stream, index):
    """Yield the message records of one chunk of an MCAP file."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk
    stream.seek(index.chunk_start_offset + 9)  # opcode + record length
    chunk = Chunk.read(ReadDataStream(stream))
    for record in breakup_chunk(chunk):
        if isinstance(record, Message):
            yield record


def _cut_copy(bag, tmp_path, fraction):
    """Copy a rosbag2 directory into ``tmp_path`` with its MCAP cut at ``fraction``."""
    copy = tmp_path / bag.name
    shutil.copytree(bag, copy)
    (mcap,) = list(copy.glob('*.mcap'))
    data = mcap.read_bytes()
    cut = int(len(data) * fraction)
    mcap.write_bytes(data[:cut])
    return copy, cut


def _params(bag):
    return session_params(parameters_from_yaml(str(bag.parent / f'{bag.name}.params.yaml')))


_FULL = {}


def _full_replay(bag):
    """Return the replay of the intact bag (once per bag)."""
    if bag not in _FULL:
        with B.BagReader(bag) as reader:
            _FULL[bag] = replay(reader, _params(bag))
    return _FULL[bag]


@pytest.mark.parametrize('fraction', CUTS)
@pytest.mark.parametrize('bag', shipped_bags(), ids=lambda p: p.name)
def test_cut_bag_gives_back_what_was_written_and_replays_the_same(bag, fraction, tmp_path):
    (mcap,) = list(bag.glob('*.mcap'))
    copy, cut = _cut_copy(bag, tmp_path, fraction)
    before = messages_before(mcap, cut)
    with B.BagReader(copy) as reader:
        recovery = reader.recovery
        assert recovery is not None
        assert recovery.messages >= 0.9 * before, (recovery.messages, before)
        assert recovery.messages <= recovery.expected_messages
        result = replay(reader, _params(bag))
    full = _full_replay(bag)
    end = recovery.end_ns  # the last tick may miss inputs logged at the same instant
    assert result.start_ns == full.start_ns
    same_span = [s for s in full.steps if s.t_ns < end]
    assert len(same_span) > 0.4 * len(full.steps) * fraction
    assert [s for s in result.steps if s.t_ns < end] == same_span


def test_replay_command_says_recovered_and_compares_the_recovered_part(tmp_path, capsys):
    bag = shipped_bags()[0]
    copy, _ = _cut_copy(bag, tmp_path, 0.8)
    summary = tmp_path / 's.json'
    rc, out, err = run_cli(capsys, copy, '--params', bag.parent / f'{bag.name}.params.yaml',
                           '--compare', '--no-progress', '--summary', summary)
    assert rc == C.EXIT_RECOVERED == 3, out + err
    assert C.EXIT_RECOVERED not in (C.EXIT_OK, C.EXIT_COMPARE_FAILED, C.EXIT_ERROR)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('replay: warning: damaged bag')
    assert 'recovered' in lines[0] and 'lost' in lines[0] and 'log time' in lines[0]
    assert 'compare PASSED' in out
    import json
    info = json.loads(summary.read_text())
    assert info['recovered']['lost_messages'] > 0
    rc, out, _ = run_cli(capsys, '--help')
    assert rc == 0 and '3 recovered' in ' '.join(out.split())


def test_perturbed_guidance_still_fails_compare_on_a_recovered_bag(tmp_path, capsys):
    from replay_helpers import params_file
    bag = shipped_bags()[0]
    copy, _ = _cut_copy(bag, tmp_path, 0.5)
    values = parameters_from_yaml(str(bag.parent / f'{bag.name}.params.yaml'))
    values['safety_factor'] = float(values.get('safety_factor', 2.0)) + 1.0
    perturbed = params_file(tmp_path / 'p.yaml', 'guidance_node', **values)
    rc, out, err = run_cli(capsys, copy, '--params', perturbed, '--compare', '--no-progress')
    assert rc == C.EXIT_COMPARE_FAILED, out + err


@pytest.mark.parametrize('fraction', [1.0, 0.8])
def test_mcap_directory_without_metadata_is_recovered(tmp_path, fraction, capsys):
    bag = shipped_bags()[-1]
    copy, _ = _cut_copy(bag, tmp_path, fraction)
    (copy / 'metadata.yaml').unlink()  # a recorder that never finished writes none
    with B.BagReader(copy) as reader:
        recovery = reader.recovery
        result = replay(reader, _params(bag))
    assert recovery is not None and recovery.expected_messages is None
    full = _full_replay(bag)
    if fraction == 1.0:
        assert 'metadata.yaml missing' in recovery.damage
        assert result.steps == full.steps
    else:
        assert [s for s in result.steps if s.t_ns < recovery.end_ns] == [
            s for s in full.steps if s.t_ns < recovery.end_ns]
    rc, out, err = run_cli(capsys, copy, '--params', bag.parent / f'{bag.name}.params.yaml',
                           '--compare', '--no-progress')
    assert rc == C.EXIT_RECOVERED and 'compare PASSED' in out, out + err


def _sqlite3_copy_of(bag, path):
    """Write the messages of a shipped bag into a sqlite3 rosbag2 directory; return them."""
    with B.BagReader(bag) as reader:
        messages = list(reader.messages())
    store = B.jazzy_typestore()
    conns = {}
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        for m in messages:
            if m.topic not in conns:
                conns[m.topic] = writer.add_connection(m.topic, m.msgtype, typestore=store)
            writer.write(conns[m.topic], m.log_time_ns, m.data)
    return messages


_TORN_WRITER = """
import os, signal, sqlite3, sys
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
conn.execute('PRAGMA journal_mode=DELETE')
conn.execute('PRAGMA cache_size=1')  # dirty pages go to the database file before the commit
rows = conn.execute('SELECT topic_id, timestamp, data FROM messages ORDER BY id DESC '
                    'LIMIT 3000').fetchall()
conn.execute('BEGIN')
for topic_id, t_ns, data in rows:
    conn.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)',
                 (topic_id, t_ns + 10**12, data))
os.kill(os.getpid(), signal.SIGKILL)  # power loss before the COMMIT
"""


def test_sqlite3_bag_with_a_torn_last_transaction_is_recovered(tmp_path, capsys):
    bag = shipped_bags()[0]
    path = tmp_path / 'sq'
    messages = _sqlite3_copy_of(bag, path)
    (db3,) = list(path.glob('*.db3'))
    intact = db3.read_bytes()
    done = subprocess.run([sys.executable, '-c', _TORN_WRITER, str(db3)])
    assert done.returncode == -signal.SIGKILL
    journal = db3.with_name(db3.name + '-journal')
    assert journal.stat().st_size > 0 and db3.read_bytes() != intact  # torn pages on disk
    (path / 'metadata.yaml').unlink()  # written only when the recorder closes
    with B.BagReader(path) as reader:
        got = list(reader.messages())
        recovery = reader.recovery
    assert recovery is not None and 'torn' in recovery.damage
    assert [(m.topic, m.log_time_ns, m.data) for m in got] == [
        (m.topic, m.log_time_ns, m.data) for m in messages]
    assert journal.stat().st_size > 0  # the bag itself is never written to
    rc, out, err = run_cli(capsys, path, '--params', bag.parent / f'{bag.name}.params.yaml',
                           '--compare', '--no-progress')
    assert rc == C.EXIT_RECOVERED and 'compare PASSED' in out, out + err


def test_sqlite3_bag_missing_messages_its_metadata_lists_is_recovered(tmp_path):
    import sqlite3
    bag = shipped_bags()[0]
    path = tmp_path / 'sq'
    messages = _sqlite3_copy_of(bag, path)
    (db3,) = list(path.glob('*.db3'))
    conn = sqlite3.connect(db3)
    last = conn.execute('SELECT MAX(id) FROM messages').fetchone()[0]
    conn.execute('DELETE FROM messages WHERE id > ?', (last - 500,))
    conn.commit()
    conn.close()
    with B.BagReader(path) as reader:
        got = list(reader.messages())
        recovery = reader.recovery
    assert recovery is not None and recovery.lost_messages == 500
    assert len(got) == len(messages) - 500
