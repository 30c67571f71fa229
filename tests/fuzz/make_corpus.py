"""Writes the fuzz seed corpus (tests/fuzz/corpus/): two small valid files of the current version
(grains with contact history; the fluid grid), the committed version-1 file (tests/fixtures/; a
version-1 file has no section-table checksum, so mutations of its headers reach the header checks)
and damaged variants of them. Run: /usr/bin/python3 tests/fuzz/make_corpus.py"""
import os
import shutil
import struct
import sys
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "python"))
import numpy as np  # noqa: E402

import tillsim.format as tf  # noqa: E402
from tillsim.builder import Simulation  # noqa: E402

out = os.path.join(HERE, "corpus")
os.makedirs(out, exist_ok=True)


def build(name, fluid=False):
    sim = Simulation(name)
    sim.set_domain(length=(0.08, 0.08, 0.12), periodic=(True, False))
    sim.add_random_grains(4, radius_mean=0.01, seed=1)
    sim.set_bottom_wall(True)
    sim.set_top_wall(mode="stress", sigma0=1e3, mass=1.0)
    sim.set_time(t_end=0.01, file_dt=0.005)
    sim.set_profile([0.01, 0.07], [0.0, 0.01])
    if fluid:
        sim.set_fluid(grid=(3, 3, 4))
    path = os.path.join(out, name + ".bin")
    sim.write(path)
    return path


valid = build("valid_grains")
build("valid_fluid", fluid=True)
data = open(valid, "rb").read()


def put(name, b):
    with open(os.path.join(out, name), "wb") as f:
        f.write(b)


put("truncated_header.bin", data[:20])
put("truncated_section.bin", data[: len(data) // 2])
put("bad_magic.bin", b"XILLSIM\0" + data[8:])
put("version_3.bin", data[:8] + struct.pack("<I", 3) + data[12:])
assert data.count(b"grains/velocity\0") == 1
put("name_flipped.bin", data.replace(b"grains/velocity\0", b"grains/velocitx\0"))  # table checksum
shutil.copyfile(os.path.join(HERE, "..", "fixtures", "format_v1_small.bin"), os.path.join(out, "valid_v1.bin"))
put("many_sections.bin", data[:12] + struct.pack("<I", 0xFFFFFFFF) + data[16:])
flip = bytearray(data)
flip[data.index(b"grains/x\0") + 96 + 5] ^= 0xFF  # a payload byte: its section's CRC32
put("bad_crc.bin", bytes(flip))
put("trailing.bin", data + b"\0" * 8)
# Valid CRCs but bad values: history pointing nowhere, a huge shape, a wrong dtype.
s = dict(tf.read(valid, mmap=False))
s2 = dict(s)
s2["history/offset"] = np.array([0, 3, 3, 3, 3], dtype=np.uint64)
s2["history/partner"] = np.array([7, 0, 0xFFFFFFF5], dtype=np.uint32)
s2["history/delta_t"] = np.zeros((3, 3))
tf.write(os.path.join(out, "history_bad.bin"), s2, check=False)
# material/E as f32: the writer converts known sections to their dtype, so write it under an unknown
# name of the same length, rename it in the section header and store the new table checksum.
s3 = {k: v for k, v in s.items() if k != "material/E"}
s3["material/e"] = np.float32(1e8)
f32 = os.path.join(out, "dtype_f32.bin")
with warnings.catch_warnings():  # material/e is one character from material/E, as intended
    warnings.simplefilter("ignore", tf.FormatWarning)
    tf.write(f32, s3, check=False)
raw = open(f32, "rb").read()
assert raw.count(b"material/e\0") == 1
put("dtype_f32.bin", bytes(tf._seal_table(bytearray(raw.replace(b"material/e\0", b"material/E\0")))))
s4 = dict(s)
s4["grains/radius"] = np.array([-1.0, np.nan, 0.0, 1e308])
tf.write(os.path.join(out, "radius_bad.bin"), s4, check=False)
print("corpus:", sorted(os.listdir(out)))
