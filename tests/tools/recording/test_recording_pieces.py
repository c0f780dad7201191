"""A recording written while its run goes on: rows sent in pieces hold what one write of the
finished run holds, and the pieces are planned so that only the last chunk is left at the end."""
from __future__ import annotations

import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402
from rrd_files import read, same_content, verify  # noqa: E402

from mckibben_biped.robot.run import RunConfig  # noqa: E402
from mckibben_biped.tools import walking  # noqa: E402
from mckibben_biped.tools.recording import rrd as recording  # noqa: E402


def test_rows_sent_in_pieces_equal_rows_sent_at_once(run_and_rrd, tmp_path):
    res = run_and_rrd[0]
    n = len(res.log)
    for name, edges in (("whole", [0, n]), ("pieces", [0, 3, 777, 1000, 1001, n])):
        rec = rr.RecordingStream(recording.APP_ID)
        rec.save(tmp_path / f"{name}.rrd")
        for a, b in zip(edges[:-1], edges[1:]):
            recording.Rows(rr, res.robot, res.config.actuation, 20, 10).send(rec, res, a, b)
        rec.disconnect()
    got = same_content(tmp_path / "pieces.rrd", tmp_path / "whole.rrd")
    assert len(got["/world/robot/foot_r"]["t"]) == n // 20


def test_recorded_during_the_run_equals_recorded_after(tmp_path):
    """`walk --rerun` sends the rows in pieces while the run goes on; the file holds exactly
    what one write of the finished run holds (same entities, times and values)."""
    cfg = RunConfig(gait="walk", actuation="single", duration_s=4.7)   # pieces of 2 s and a rest
    res = recording.walk_recorded(cfg, tmp_path / "during.rrd")
    assert res.config.actuation == "single"
    recording.write_rrd(res, tmp_path / "after.rrd")
    during = same_content(tmp_path / "during.rrd", tmp_path / "after.rrd")
    assert len(RrdReader(str(tmp_path / "during.rrd")).blueprints()) == 1
    assert len(during["/joints/right"]["t"]) == round(4.7 * recording.SCALAR_HZ)


def test_rows_of_pieces_are_the_rows_of_the_whole():
    for stride in (1, 7, 10, 20):
        whole = list(range(10_000))[recording._rows(0, 10_000, stride)]
        edges = [0, 3, 500, 1999, 2000, 6001, 10_000]
        pieces = [i for a, b in zip(edges[:-1], edges[1:]) for i in range(10_000)[recording._rows(a, b, stride)]]
        assert pieces == whole


def _pieces_planned(total_rows, feeds):
    """Where a recording of a run of `total_rows` log rows would send rows, fed after each of
    `feeds` (log lengths), if every feed found the writer idle."""
    rec = recording.Recording.__new__(recording.Recording)
    rec.total_rows, rec.batch_rows = total_rows, 2000
    rec._sent, rec._chunk = 0, 500
    sent = []
    for n in feeds:
        if rec._due(n):
            sent.append(n)
            rec._sent = n
    return sent


def test_only_the_last_chunk_is_left_for_the_end_of_the_run():
    # 10 s at 1 kHz in chunks of 500: pieces of 2 s, everything but the last chunk one chunk
    # before the end, and nothing at the run's last feed (finish() sends that chunk)
    assert _pieces_planned(10_000, range(0, 10_001, 500)) == [2000, 4000, 6000, 8000, 9500]
    # a run that ends on a shorter chunk, and one whose length is not known
    assert _pieces_planned(4700, [0, 500, 1000, 1500, 2000, 2500, 3000, 3500, 4000, 4500, 4700]) == \
        [2000, 4000, 4500]
    assert _pieces_planned(None, range(0, 10_001, 500)) == [2000, 4000, 6000, 8000, 10_000]
    # feeds the writer missed (busy) change nothing: the chunk's length is the runner's
    assert _pieces_planned(10_000, [0, 500, 2000, 4000, 6000, 8000, 8500, 9000, 9500, 10_000]) == \
        [2000, 4000, 6000, 8000, 9500]


def test_the_recording_plans_by_the_runners_chunk_length(tmp_path, monkeypatch):
    """walk_recorded hands the recording the runner's chunk length (robot.run.Runner.chunk_steps),
    which _due plans the last piece by: a runner stepping other chunks is planned by its own."""
    r = walking.runner(None)
    seen = []
    real = recording.Recording.__init__

    def init(self, *a, **k):
        real(self, *a, **k)
        seen.append(self._chunk)
    monkeypatch.setattr(recording.Recording, "__init__", init)
    monkeypatch.setattr(r, "chunk_steps", 250)
    recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=0.6), tmp_path / "c.rrd")
    assert seen == [250]
    rec = recording.Recording.__new__(recording.Recording)
    rec.total_rows, rec.batch_rows, rec._sent, rec._chunk = 10_000, 20_000, 0, 250   # no piece by length
    assert [n for n in (9500, 9750) if rec._due(n)] == [9750]   # one 250-row chunk to go, not 500


def test_a_walk_recorded_in_pieces_passes_reruns_own_verify(tmp_path):
    """rerun's own checker reads the file a recording writes while its run goes on (opening,
    5 s pieces, the flush before the last chunk, the footer) and finds it sound."""
    out = recording.walk_recorded(RunConfig(gait="walk", actuation="bundle", duration_s=6.0), tmp_path / "v.rrd")
    assert not out.fell
    verify([tmp_path / "v.rrd"])
    assert read(tmp_path / "v.rrd")[0]["/joints/right"]["t"][-1] > 5.9


def test_a_file_without_its_footer_fails_reruns_verify(tmp_path):
    """The check above can fail: rerun's verify refuses a file written without its footer (the
    manifest of every chunk), which the recordings always write."""
    res = walking.walk(RunConfig(gait="walk", actuation="bundle", duration_s=0.3))
    rec = rr.RecordingStream(recording.APP_ID, send_properties=False)
    path = tmp_path.parent / f"{tmp_path.name}_no_footer.rrd"   # outside tmp_path: every file in it is verified
    rec.save(path, write_footer=False)
    recording.Rows(rr, res.robot, "bundle", 20, 10).send(rec, res, 0, len(res.log))
    rec.disconnect()
    with pytest.raises(AssertionError, match="footer"):
        verify([path])
