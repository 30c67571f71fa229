"""tillsim.format versions: version 2's section-table checksum, the committed version-1 file, and the
warning for an unknown section name one edit away from a known one (docs/format.md)."""
import os
import pathlib
import struct
import subprocess
import warnings
import zlib

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation

V1_FIXTURE = pathlib.Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "format_v1_small.bin"


def moving_sim():
    sim = Simulation("versions")
    sim.set_domain(length=(0.1, 0.1, 0.1), periodic=(True, True))
    sim.add_random_grains(3, radius_mean=0.01, seed=2)
    sim.set_time(t_end=0.01, file_dt=0.005)
    return sim


def write_moving(path):
    s = moving_sim().sections()
    s["grains/velocity"] = np.array([[0.1, 0.0, 0.2], [0.2, -0.05, 0.2], [0.3, 0.0, -0.1]])
    tf.write(path, s)
    return s


def table_crc(data):
    """The section-table CRC from the specification: the file header with bytes 16..19 as zero, then
    every 96-byte section header in file order."""
    hdr = bytearray(data[:24])
    hdr[16:20] = b"\0\0\0\0"
    c = zlib.crc32(bytes(hdr))
    n = struct.unpack_from("<I", data, 12)[0]
    pos = 24
    for _ in range(n):
        c = zlib.crc32(bytes(data[pos:pos + 96]), c)
        nbytes = struct.unpack_from("<Q", data, pos + 88)[0]
        pos += 96 + nbytes + (-nbytes) % 8
    return c & 0xFFFFFFFF


def replace_once(data, old, new):
    assert len(old) == len(new) and data.count(old) == 1, old
    return data.replace(old, new)


def expect_error(path, *pieces):
    with pytest.raises(tf.FormatError) as e:
        tf.read(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(os.fspath(path) + ": "), msg
    for p in pieces:
        assert p in msg, (p, msg)


def test_writer_writes_version_2_and_the_table_checksum(tmp_path):
    p = tmp_path / "v2.bin"
    write_moving(p)
    data = p.read_bytes()
    magic, version, n, table, reserved = struct.unpack_from("<8sIIII", data, 0)
    assert (magic, version, reserved) == (b"TILLSIM\0", 2, 0) and tf.VERSION == 2
    assert table == table_crc(data)
    assert tf.SUPPORTED_VERSIONS == (1, 2)


def test_flipped_section_name_is_refused(tmp_path):
    """A flipped byte in a name turned grains/velocity into an unknown section: the grains started
    at rest and nothing said so."""
    p = tmp_path / "flipped.bin"
    write_moving(p)
    p.write_bytes(replace_once(p.read_bytes(), b"grains/velocity\0", b"grains/velocitx\0"))
    expect_error(p, "section table checksum mismatch")


def test_sampled_one_bit_changes_are_refused(tmp_path):
    """Every 13th byte of the file, and every byte of the file header and of one section header:
    headers are covered by the table checksum, payloads by their CRC, padding by being zero."""
    good = tmp_path / "good.bin"
    write_moving(good)
    data = good.read_bytes()
    off = data.index(b"grains/velocity\0")
    offsets = sorted(set(range(0, len(data), 13)) | set(range(24)) | set(range(off, off + 96)))
    p = tmp_path / "m.bin"
    accepted = []
    for k in offsets:
        m = bytearray(data)
        m[k] ^= 1 << (k % 8)
        p.unlink(missing_ok=True)  # a new file each time: ext4 flushes a file truncated and rewritten
        p.write_bytes(bytes(m))
        try:
            tf.read(p)
            accepted.append(k)
        except tf.FormatError:
            pass
    assert accepted == []


def test_non_zero_padding_is_refused(tmp_path):
    p = tmp_path / "pad.bin"
    s = dict(moving_sim().sections())
    s["zz/odd"] = np.array([1, 2, 3], dtype=np.uint8)
    tf.write(p, s)
    data = bytearray(p.read_bytes())
    data[-1] = 0x7F
    p.write_bytes(bytes(data))
    expect_error(p, "section 'zz/odd': padding byte 4 is not zero")


def test_unsupported_version_names_the_range(tmp_path):
    p = tmp_path / "v3.bin"
    write_moving(p)
    data = bytearray(p.read_bytes())
    struct.pack_into("<I", data, 8, 3)
    p.write_bytes(bytes(data))
    expect_error(p, "unsupported format version 3 (this reader reads versions 1 to 2)")


def test_v2_unknown_sections_skipped_and_near_misses_warned(tmp_path):
    p = tmp_path / "unknown.bin"
    s = dict(moving_sim().sections())
    s["zz/future_field"] = np.ones(8)
    tf.write(p, s)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert "zz/future_field" in tf.read(p)
    s["material/mv"] = np.ones(8)   # one substitution from material/mu
    with pytest.warns(tf.FormatWarning, match="section 'material/mv' is unknown"):
        tf.write(p, s)              # the writer warns too: it is most likely a typo
    with pytest.warns(tf.FormatWarning) as w:
        tf.read(p)
    assert [str(x.message) for x in w] == [
        f"{p}: warning: section 'material/mv' is unknown (tillsim skips it); it is one character away from "
        "'material/mu' (a misspelt or damaged name?)"]


def test_v1_fixture_reads_and_rewrites_as_v2(tmp_path):
    data = V1_FIXTURE.read_bytes()
    assert struct.unpack_from("<I", data, 8)[0] == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = tf.read(V1_FIXTURE)
    assert tf.get_name(s) == "v1_fixture" and s["grains/x"].shape == (4, 3)
    assert s["grains/velocity"][0].tolist() == [0.1, -0.2, 0.3]
    assert s["history/partner"].tolist() == [2, tf.WALL_PARTNER_BASE]
    assert s["fluid/grid"].tolist() == [3, 3, 4]
    p = tmp_path / "v2.bin"
    tf.write(p, s)
    assert struct.unpack_from("<I", p.read_bytes(), 8)[0] == 2
    r = tf.read(p)
    assert list(r) == list(s)
    for k in s:
        assert r[k].dtype == s[k].dtype and r[k].tobytes() == s[k].tobytes(), k


@pytest.mark.parametrize("name", ["grains/velocitx", "grains/velocityy", "grains/velocit", "grains/veloctiy"])
def test_v1_near_miss_names_are_warned_about(tmp_path, name):
    p = tmp_path / "near.bin"
    data = V1_FIXTURE.read_bytes()
    old = b"grains/velocity\0"
    new = (name.encode() + b"\0" * 48)[:len(old)] if len(name) <= 15 else None
    if new is None:  # a longer name: the 48-byte name field has room
        off = data.index(old)
        data = data[:off] + (name.encode() + b"\0" * 48)[:48] + data[off + 48:]
    else:
        data = replace_once(data, old, new)
    p.write_bytes(data)
    with pytest.warns(tf.FormatWarning) as w:
        s = tf.read(p)
    assert len(w) == 1
    assert str(w[0].message) == (f"{p}: warning: section '{name}' is unknown (tillsim skips it); it is one "
                                 "character away from 'grains/velocity' (a misspelt or damaged name?)")
    assert "grains/velocity" not in s


# ---- C++ <-> Python ---------------------------------------------------------------------------

def _tool():
    tool = os.environ.get("TILLSIM_FORMAT_TOOL")
    if not tool:
        pytest.skip("TILLSIM_FORMAT_TOOL is not set (path of the built tests/format_roundtrip_tool)")
    return tool


def test_cpp_and_python_rewrite_the_v1_fixture_alike(tmp_path):
    """Both readers read the version-1 file; both writers write the same version-2 bytes."""
    tool = _tool()
    cpp, py = tmp_path / "cpp.bin", tmp_path / "py.bin"
    subprocess.run([tool, str(V1_FIXTURE), str(cpp)], check=True)
    tf.write(py, tf.read(V1_FIXTURE))
    assert cpp.read_bytes() == py.read_bytes()


def test_cpp_refuses_a_flipped_name_with_exit_code_2(tmp_path):
    tool = _tool()
    p = tmp_path / "flipped.bin"
    write_moving(p)
    p.write_bytes(replace_once(p.read_bytes(), b"grains/velocity\0", b"grains/velocitx\0"))
    r = subprocess.run([tool, str(p), str(tmp_path / "o.bin")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert f"{p}: section table checksum mismatch" in r.stderr, r.stderr
