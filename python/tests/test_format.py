"""tillsim.format: round trips, damaged files, and the C++ <-> Python round trip."""
import os
import struct
import subprocess
import zlib

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation


def small_sim(n=40, seed=3):
    sim = Simulation("fmt-test")
    sim.set_domain(length=(0.2, 0.2, 0.4), periodic=(True, False))
    sim.add_random_grains(n, radius_mean=0.01, seed=seed)
    sim.set_material(E=1e8, mu=0.4, rho_s=2500.0)
    sim.set_top_wall("stress", mass=2.0, sigma0=1e4, sigma_amp=100.0, sigma_freq=2.0)
    sim.set_profile([0.0, 0.1, 0.2], [0.0, 0.0, 0.01])
    sim.set_time(t_end=1.0, file_dt=0.1)
    return sim


def random_sections(rng, n=25, m=40):
    s = small_sim(n).sections()
    # Random bits in every float field that may hold anything finite.
    def anyf(shape):
        a = rng.integers(0, 2**64, size=shape, dtype=np.uint64, endpoint=False).view(np.float64)
        return np.where(np.isfinite(a), a, 1.5)
    for k in ("grains/velocity", "grains/angular_velocity", "grains/angular_position", "grains/force",
              "grains/torque"):
        s[k] = anyf((n, 3))
    s["gravity"] = anyf(3)
    s["walls/top/force"] = anyf(())
    s["meta/seed"] = np.uint64(rng.integers(0, 2**63))
    s["time/step"] = np.int64(rng.integers(0, 2**62))
    counts = rng.multinomial(m, np.ones(n) / n)
    counts = np.minimum(counts, 5)
    m = int(counts.sum())
    s["history/offset"] = np.concatenate([[0], np.cumsum(counts)]).astype(np.uint64)
    owner = np.repeat(np.arange(n), counts)
    partner = (owner + 1 + rng.integers(0, n - 1, size=m)) % n   # another grain, never itself
    partner[::7] = tf.WALL_PARTNER_BASE + rng.integers(0, 6, size=len(partner[::7]))  # some wall contacts
    s["history/partner"] = partner.astype(np.uint32)
    s["history/delta_t"] = anyf((m, 3))
    s["grains/n_contacts"] = counts.astype(np.uint32)
    return s


def assert_bit_equal(a, b):
    assert list(a) == list(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), k


def section_offset(data, name):
    n = tf.FILE_HEADER.unpack_from(data, 0)[2]
    pos = tf.FILE_HEADER.size
    for _ in range(n):
        raw, _, _, _, _, _, _, _, nbytes = tf.SECTION_HEADER.unpack_from(data, pos)
        if raw.rstrip(b"\0").decode() == name:
            return pos
        pos += tf.SECTION_HEADER.size + nbytes + (-nbytes) % 8
    raise KeyError(name)


@pytest.fixture
def written(tmp_path):
    p = tmp_path / "a.bin"
    small_sim().write(p)
    return p


def test_round_trip_bit_exact(tmp_path):
    rng = np.random.default_rng(1)
    s = random_sections(rng)
    p = tmp_path / "rt.bin"
    tf.write(p, s)
    r = tf.read(p)
    assert_bit_equal(s, r)
    assert not os.path.exists(str(p) + ".tmp")
    # Reading back and writing again gives the same bytes.
    p2 = tmp_path / "rt2.bin"
    tf.write(p2, r)
    assert p.read_bytes() == p2.read_bytes()
    # mmap=False gives equal, writable-free copies.
    assert_bit_equal(r, tf.read(p, mmap=False))


def test_layout(written):
    data = written.read_bytes()
    magic, version, n, table, reserved = struct.unpack_from("<8sIIII", data, 0)
    assert magic == b"TILLSIM\0" and version == 2 and reserved == 0
    assert table == tf._table_crc(data, n)
    s = tf.read(written)
    assert n == len(s)
    off = section_offset(data, "grains/radius")
    raw, code, ndim, crc, s0, s1, s2, s3, nbytes = tf.SECTION_HEADER.unpack_from(data, off)
    assert off % 8 == 0 and code == 1 and ndim == 1 and (s0, s1, s2, s3) == (40, 0, 0, 0) and nbytes == 320
    payload = data[off + 96:off + 96 + nbytes]
    assert zlib.crc32(payload) == crc
    assert np.array_equal(np.frombuffer(payload, "<f8"), s["grains/radius"])
    assert s["time/t"].shape == () and s["grains/x"].shape == (40, 3)
    assert not s["grains/x"].flags.writeable


def test_unknown_section_kept_and_known_order(tmp_path, written):
    s = dict(tf.read(written))
    s = {"zz/extra": np.arange(13, dtype=np.uint8), **s, "fluid/p": np.ones((2, 3, 4), dtype=np.float32)}
    p = tmp_path / "x.bin"
    tf.write(p, s)
    r = tf.read(p)
    names = list(r)
    assert names[-2:] == ["zz/extra", "fluid/p"]           # unknown ones after the known, in dict order
    assert names[:-2] == [k for k in tf.SCHEMA if k in r]  # known ones in canonical order
    assert np.array_equal(r["fluid/p"], np.ones((2, 3, 4)))


def test_write_converts_exactly_or_refuses(tmp_path, written):
    s = dict(tf.read(written))
    s["params/max_contacts"] = 30          # Python int -> i32
    s["domain/periodic"] = [True, False]   # bools -> i32
    s["material/E"] = np.float32(1e8)      # exact in f64
    p = tmp_path / "c.bin"
    tf.write(p, s)
    r = tf.read(p)
    assert r["params/max_contacts"].dtype == np.int32 and int(r["params/max_contacts"]) == 30
    assert list(r["domain/periodic"]) == [1, 0]
    s["params/max_contacts"] = 30.5
    with pytest.raises(tf.FormatError, match="params/max_contacts"):
        tf.write(p, s)
    s["params/max_contacts"] = 30
    s["grains/radius"] = s["grains/radius"][:-1]
    with pytest.raises(tf.FormatError, match=r"section 'grains/radius': has 39 .*'grains/x' has 40 rows"):
        tf.write(p, s)
    s = dict(tf.read(written))
    s["domain/origin"] = [0.0, 0.0]
    with pytest.raises(tf.FormatError, match=r"section 'domain/origin'.*shape \[2\]"):
        tf.write(p, s)
    s = dict(tf.read(written))
    del s["material/E"]
    with pytest.raises(tf.FormatError, match="required section 'material/E' is missing"):
        tf.write(p, s)
    s = {"x/flag": np.array([True])}
    with pytest.raises(tf.FormatError, match="x/flag"):
        tf.write(p, s, check=False)


def expect_error(path, *pieces):
    with pytest.raises(tf.FormatError) as ei:
        tf.read(path)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(str(path) + ": ")
    for piece in pieces:
        assert piece in msg, msg
    return msg


def test_bad_magic(written):
    data = bytearray(written.read_bytes())
    data[0:1] = b"X"
    written.write_bytes(bytes(data))
    expect_error(written, "not a tillsim file")
    written.write_bytes(b"")
    expect_error(written, "not a tillsim file")


def test_unsupported_version(written):
    data = bytearray(written.read_bytes())
    struct.pack_into("<I", data, 8, 7)
    written.write_bytes(bytes(data))
    expect_error(written, "unsupported format version 7", "reads versions 1 to 2")


def test_crc_mismatch_names_section(written):
    data = bytearray(written.read_bytes())
    off = section_offset(data, "grains/x")
    data[off + 96 + 5] ^= 0x40
    written.write_bytes(bytes(data))
    expect_error(written, "section 'grains/x'", "checksum mismatch")
    assert tf.read(written, verify=False)["grains/x"].shape == (40, 3)


@pytest.mark.parametrize("where", ["file header", "section header", "payload", "last byte"])
def test_truncation(written, where):
    data = written.read_bytes()
    if where == "file header":
        written.write_bytes(data[:20])
        expect_error(written, "truncated", "header")
    elif where == "section header":
        off = section_offset(data, "grains/radius")
        written.write_bytes(data[:off + 50])
        expect_error(written, "truncated", "inside the header of section", "after section 'grains/x'")
    elif where == "payload":
        off = section_offset(data, "grains/velocity")
        written.write_bytes(data[:off + 96 + 10])
        expect_error(written, "truncated", "section 'grains/velocity'", "payload")
    else:
        written.write_bytes(data[:-1])
        expect_error(written, "truncated")


def test_trailing_bytes(written):
    written.write_bytes(written.read_bytes() + b"\0" * 8)
    expect_error(written, "unexpected bytes after the last")


def test_duplicate_and_bad_headers(written):
    data = bytearray(written.read_bytes())
    off = section_offset(data, "material/E")
    data[off + 48] = 42  # dtype code
    written.write_bytes(bytes(data))
    expect_error(written, "section table checksum mismatch")
    written.write_bytes(bytes(tf._seal_table(data)))  # a header written so: the structural check names it
    expect_error(written, "section 'material/E'", "dtype code 42")
    data[off + 48] = 2   # f32: byte length no longer matches
    written.write_bytes(bytes(tf._seal_table(data)))
    expect_error(written, "section 'material/E'", "byte length")


def test_missing_file(tmp_path):
    expect_error(tmp_path / "nope.bin", "cannot open")


def test_atomic_write_failure_leaves_old_file(tmp_path, written):
    s = tf.read(written)
    d = tmp_path / "ro"
    d.mkdir()
    target = d / "a.bin"
    tf.write(target, s)
    before = target.read_bytes()
    os.chmod(d, 0o500)
    try:
        if os.access(d, os.W_OK):
            pytest.skip("running as a user who can write to read-only folders (root)")
        with pytest.raises(OSError, match="cannot write"):
            tf.write(target, s)
    finally:
        os.chmod(d, 0o700)
    assert target.read_bytes() == before
    assert not os.path.exists(str(target) + ".tmp")


def test_write_failure_full_disk(tmp_path, written):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    s = tf.read(written)
    link = tmp_path / "full.bin"
    os.symlink("/dev/full", str(link) + ".tmp")  # the temporary file lands on a full device
    with pytest.raises(OSError, match="cannot write"):
        tf.write(link, s)
    assert not link.exists()


# ---- C++ <-> Python ---------------------------------------------------------------------------

def _tool():
    tool = os.environ.get("TILLSIM_FORMAT_TOOL")
    if not tool:
        pytest.skip("TILLSIM_FORMAT_TOOL is not set (path of the built tests/format_roundtrip_tool)")
    if not os.path.exists(tool):
        pytest.fail(f"TILLSIM_FORMAT_TOOL={tool} does not exist")
    return tool


def test_cpp_round_trip_bit_exact(tmp_path):
    tool = _tool()
    rng = np.random.default_rng(7)
    s = random_sections(rng, n=60, m=120)
    a, b = tmp_path / "py.bin", tmp_path / "cpp.bin"
    tf.write(a, s)
    subprocess.run([tool, str(a), str(b)], check=True)
    assert_bit_equal(tf.read(a), tf.read(b))
    assert a.read_bytes() == b.read_bytes()  # same canonical order, same bytes


def test_cpp_round_trip_builder_file(tmp_path):
    tool = _tool()
    a, b = tmp_path / "py.bin", tmp_path / "cpp.bin"
    small_sim(200).write(a)
    subprocess.run([tool, str(a), str(b)], check=True)
    assert a.read_bytes() == b.read_bytes()


def test_cpp_rejects_damage_with_exit_code_2(tmp_path, written):
    tool = _tool()
    data = bytearray(written.read_bytes())
    off = section_offset(data, "grains/radius")
    data[off + 96] ^= 1
    written.write_bytes(bytes(data))
    r = subprocess.run([tool, str(written), str(tmp_path / "o.bin")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "section 'grains/radius'" in r.stderr and "checksum" in r.stderr


def test_cpp_fills_missing_optional_sections(tmp_path, written):
    tool = _tool()
    s = dict(tf.read(written))
    for k in ("grains/velocity", "stop/below_since", "history/offset", "history/partner", "history/delta_t"):
        del s[k]
    a, b = tmp_path / "py.bin", tmp_path / "cpp.bin"
    tf.write(a, s)
    subprocess.run([tool, str(a), str(b)], check=True)
    r = tf.read(b)
    assert np.all(r["grains/velocity"] == 0) and float(r["stop/below_since"]) == -1.0
    assert np.all(r["history/offset"] == 0) and r["history/partner"].shape == (0,)


@pytest.mark.parametrize("shape", [(0, 2**62), (2**62, 0, 3), (0, 2**63, 2**63)])
def test_unknown_empty_section_of_absurd_shape(written, shape):
    """An unknown section with no payload but a shape numpy cannot hold: a FormatError naming the
    file and the section, not numpy's ValueError."""
    data = bytearray(written.read_bytes())
    n = tf.FILE_HEADER.unpack_from(data, 0)[2]
    struct.pack_into("<I", data, 12, n + 1)
    dims = list(shape) + [0] * (tf.MAX_DIMS - len(shape))
    data += tf.SECTION_HEADER.pack(b"zz/huge", 1, len(shape), zlib.crc32(b""), *dims, 0)
    written.write_bytes(bytes(tf._seal_table(data)))  # a well-formed table: the shape is the problem
    expect_error(written, "section 'zz/huge'", "shape")
