"""tillsim.series: lazy, memory-mapped access to a run's snapshots."""
import numpy as np
import pytest

from synthetic import write_series
from tillsim.series import Series


def test_indexing_times_and_slices(tmp_path):
    paths = write_series(tmp_path, "ser", [0.0, 0.5, 1.0, 1.5, 2.0])
    (tmp_path / "ser-other.output00000.bin").write_bytes(open(paths[0], "rb").read())  # another name
    s = Series("ser", output_dir=tmp_path)
    assert len(s) == 5 and s.paths == paths
    np.testing.assert_allclose(s.times, [0.0, 0.5, 1.0, 1.5, 2.0])
    assert float(s[0]["time/t"]) == 0.0
    assert float(s[-1]["time/t"]) == 2.0 and float(s.last()["time/t"]) == 2.0
    assert isinstance(s[0]["grains/x"], np.ndarray) and not s[0]["grains/x"].flags.writeable
    assert float(s.at_time(1.2)["time/t"]) == 1.0
    assert s.index_at(1.2, "before") == 2 and s.index_at(1.2, "after") == 3
    with pytest.raises(ValueError, match="^t: no snapshot at or after"):
        s.index_at(3.0, "after")
    sub = s[1::2]
    assert isinstance(sub, Series) and len(sub) == 2
    np.testing.assert_allclose(sub.times, [0.5, 1.5])
    np.testing.assert_allclose(s.between(0.4, 1.1).times, [0.5, 1.0])
    assert [float(x["time/t"]) for x in s] == [0.0, 0.5, 1.0, 1.5, 2.0]
    with pytest.raises(IndexError):
        s[5]
    with pytest.raises(TypeError):
        s["a"]


def test_numbering_order_and_missing(tmp_path):
    paths = write_series(tmp_path, "n", [float(i) for i in range(12)])
    s = Series("n", output_dir=tmp_path, cache=2)
    assert [int(p[-9:-4]) for p in s.paths] == list(range(12))
    for i in range(12):
        assert float(s[i]["time/t"]) == i
    assert len(s._cache) <= 2
    with pytest.raises(FileNotFoundError, match="^name: no snapshots"):
        Series("absent", output_dir=tmp_path)
    assert len(Series(paths=paths[:3])) == 3
