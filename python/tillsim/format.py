"""The tillsim binary format, version 2 (version 1 is still read), on numpy (specification:
docs/format.md).

A file is a 24-byte header (magic, version, section count, and from version 2 on the CRC32 of the
section table) followed by named sections, each a 96-byte header (name, dtype code, ndim, CRC32 of
the payload, shape[4], byte length) and a payload padded with zeros to a multiple of 8 bytes.
Everything is little-endian.

    >>> import tillsim.format as tf
    >>> s = tf.read("output/sim.output00003.bin")     # {name: numpy array}
    >>> s["grains/x"].shape, float(s["time/t"])
    >>> tf.write("input/copy.bin", s)

``read`` maps the file (``np.memmap``) and returns read-only views; copy an array
(``np.array(a)``) before changing it in place.  Scalars are 0-d arrays.  Problems raise
``FormatError`` with a one-line message naming the file and, where there is one, the section.
An unknown section whose name is one character away from a known one is reported with a
``FormatWarning`` (most likely a misspelt or damaged name).

This module and src/format.cpp are the only places that know the byte layout.
"""

import os
import struct
import warnings
import zlib

import numpy as np

__all__ = [
    "FormatError", "FormatWarning", "read", "write", "MAGIC", "VERSION", "SUPPORTED_VERSIONS", "DTYPE_CODES", "SCHEMA",
    "get_name", "name_array", "check_schema",
]

MAGIC = b"TILLSIM\0"
VERSION = 2                   # the version this module writes
SUPPORTED_VERSIONS = (1, 2)   # versions it reads
FILE_HEADER = struct.Struct("<8sIIII")                 # magic, version, n_sections, table CRC32 (v2), reserved
TABLE_CRC_OFFSET = 16
SECTION_HEADER = struct.Struct("<48sBBxxI4QQ")         # name, dtype, ndim, pad[2], crc32, shape[4], nbytes
assert FILE_HEADER.size == 24 and SECTION_HEADER.size == 96
MAX_DIMS = 4
NAME_BYTES = 48

# dtype code -> numpy dtype (little-endian).  0 and codes above 7 are invalid (versions 1 and 2).
DTYPE_CODES = {
    1: np.dtype("<f8"), 2: np.dtype("<f4"), 3: np.dtype("<i4"), 4: np.dtype("<u4"),
    5: np.dtype("<i8"), 6: np.dtype("<u8"), 7: np.dtype("u1"),
}
_CODE_OF = {dt: code for code, dt in DTYPE_CODES.items()}
_DTYPE_NAME = {1: "f64", 2: "f32", 3: "i32", 4: "u32", 5: "i64", 6: "u64", 7: "u8"}

# Known sections in canonical order: name -> (dtype code, shape, required).
# Shape entries: an int, "N" (grains), "N+1", "M" (history entries), "P" (profile points) or "n" (any).
_F64, _F32, _I32, _U32, _I64, _U64, _U8 = 1, 2, 3, 4, 5, 6, 7
SCHEMA = {
    "meta/name": (_U8, ("n",), False),
    "meta/seed": (_U64, (), False),
    "time/t": (_F64, (), False),
    "time/t_end": (_F64, (), True),
    "time/file_dt": (_F64, (), True),
    "time/step": (_I64, (), False),
    "time/file_index": (_I64, (), False),
    "time/dt_eps": (_F64, (), False),
    "params/dt": (_F64, (), False),
    "params/max_contacts": (_I32, (), False),
    "material/E": (_F64, (), True),
    "material/mu": (_F64, (), True),
    "material/rho_s": (_F64, (), True),
    "material/gamma_n": (_F64, (), False),
    "domain/origin": (_F64, (3,), True),
    "domain/length": (_F64, (3,), True),
    "domain/periodic": (_I32, (2,), False),
    "gravity": (_F64, (3,), False),
    "walls/bottom": (_I32, (), False),
    "walls/top/mode": (_I32, (), False),
    "walls/top/z": (_F64, (), False),
    "walls/top/vz": (_F64, (), False),
    "walls/top/mass": (_F64, (), False),
    "walls/top/force": (_F64, (), False),
    "walls/top/sigma0": (_F64, (), False),
    "walls/top/sigma_amp": (_F64, (), False),
    "walls/top/sigma_freq": (_F64, (), False),
    "walls/top/velocity": (_F64, (), False),
    "walls/top/mu": (_F64, (), False),
    "profile/y": (_F64, ("P",), False),
    "profile/vx": (_F64, ("P",), False),
    "stop/enabled": (_I32, (), False),
    "stop/rate": (_F64, (), False),
    "stop/hold_time": (_F64, (), False),
    "stop/below_since": (_F64, (), False),
    "grains/x": (_F64, ("N", 3), True),
    "grains/radius": (_F64, ("N",), True),
    "grains/velocity": (_F64, ("N", 3), False),
    "grains/angular_velocity": (_F64, ("N", 3), False),
    "grains/angular_position": (_F64, ("N", 3), False),
    "grains/force": (_F64, ("N", 3), False),
    "grains/torque": (_F64, ("N", 3), False),
    "grains/flags": (_U32, ("N",), False),
    "grains/n_contacts": (_U32, ("N",), False),
    "history/offset": (_U64, ("N+1",), False),
    "history/partner": (_U32, ("M",), False),
    "history/delta_t": (_F64, ("M", 3), False),
    # Pore-pressure grid (optional; docs/format.md "Pore-pressure grid"). Cell fields are [Z, Y, X]
    # with (X, Y, Z) = fluid/grid; check_schema checks that.
    "fluid/enabled": (_I32, (), False),
    "fluid/grid": (_I32, (3,), False),
    "fluid/eta": (_F64, (), False),
    "fluid/beta_f": (_F64, (), False),
    "fluid/k_c": (_F64, (), False),
    "fluid/rho_f": (_F64, (), False),
    "fluid/phi_min": (_F64, (), False),
    "fluid/phi_max": (_F64, (), False),
    "fluid/p_top": (_F64, (), False),
    "fluid/p_top_amp": (_F64, (), False),
    "fluid/p_top_freq": (_F64, (), False),
    "fluid/gradient": (_F64, (2,), False),
    "fluid/tolerance": (_F64, (), False),
    "fluid/max_iter": (_I32, (), False),
    "fluid/n_dem": (_I32, (), False),
    "fluid/side_bc": (_I32, (2,), False),
    "fluid/max_unconverged": (_I32, (), False),
    "fluid/fixed_porosity": (_I32, (), False),
    "fluid/solver": (_I32, (), False),
    "fluid/unconverged": (_I32, (), False),
    "fluid/pressure": (_F64, ("n", "n", "n"), False),
    "fluid/porosity": (_F64, ("n", "n", "n"), False),
    "fluid/dphi_dt": (_F64, ("n", "n", "n"), False),
    "fluid/permeability": (_F64, ("n", "n", "n"), False),
    "fluid/velocity": (_F64, ("n", "n", "n", 3), False),
    "fluid/grain_force": (_F64, ("N", 3), False),
    "fluid/grain_load": (_F64, ("N",), False),
}
FLUID_CELL_FIELDS = ("fluid/pressure", "fluid/porosity", "fluid/dphi_dt", "fluid/permeability", "fluid/velocity")
MAX_PROFILE_POINTS = 64
WALL_PARTNER_BASE = 0xFFFFFFF0
FLAG_FIXED = 1
FLAG_DRIVEN = 2


class FormatError(ValueError):
    """A file (or a dictionary to be written) that is not a valid tillsim file."""


class FormatWarning(UserWarning):
    """A file that reads, but holds something most likely unintended (a near-miss section name)."""


def _err(where, msg, section=None):
    if section is not None:
        return FormatError(f"{where}: section '{section}': {msg}")
    return FormatError(f"{where}: {msg}")


def _shape_str(shape):
    return "[" + ",".join(str(int(s)) for s in shape) + "]"


def _want_str(code, spec):
    if not spec:
        return f"{_DTYPE_NAME[code]} scalar (shape [])"
    return f"{_DTYPE_NAME[code]} with shape [" + ",".join(str(s) for s in spec) + "]"


def _valid_name(name):
    return 0 < len(name) < NAME_BYTES and all(0x21 <= ord(c) <= 0x7E for c in name)


def _one_edit_apart(a, b):
    """True when a and b differ by one substitution, insertion, deletion or swap of neighbours."""
    if a == b or abs(len(a) - len(b)) > 1:
        return False
    s, l = (a, b) if len(a) <= len(b) else (b, a)
    i = 0
    while i < len(s) and s[i] == l[i]:
        i += 1
    if len(s) != len(l):
        return s[i:] == l[i + 1:]
    return s[i + 1:] == l[i + 1:] or (i + 1 < len(s) and s[i] == l[i + 1] and s[i + 1] == l[i]
                                      and s[i + 2:] == l[i + 2:])


def near_miss_name(name):
    """The known section name one edit away from name (see _one_edit_apart), or None."""
    if name in SCHEMA:
        return None
    return next((k for k in SCHEMA if _one_edit_apart(name, k)), None)


def _warn_near_misses(names, where):
    for name in names:
        near = near_miss_name(name)
        if near is not None:
            warnings.warn(FormatWarning(f"{where}: warning: section '{name}' is unknown (tillsim skips it); it is one "
                                        f"character away from '{near}' (a misspelt or damaged name?)"), stacklevel=3)


def _table_crc(buf, n_sections):
    """The section-table CRC32 of a version-2 image: the file header with its CRC field as zero,
    then every section header in file order; None when the headers run past the end of buf."""
    hdr = bytearray(bytes(buf[:FILE_HEADER.size]))
    hdr[TABLE_CRC_OFFSET:TABLE_CRC_OFFSET + 4] = b"\0\0\0\0"
    crc = zlib.crc32(bytes(hdr))
    pos, size = FILE_HEADER.size, len(buf)
    for _ in range(n_sections):
        if size - pos < SECTION_HEADER.size:
            return None
        sh = bytes(buf[pos:pos + SECTION_HEADER.size])
        crc = zlib.crc32(sh, crc)
        nbytes = SECTION_HEADER.unpack(sh)[-1]
        pos += SECTION_HEADER.size + nbytes + (-nbytes) % 8
        if pos > size:
            return None
    return crc & 0xFFFFFFFF


def _seal_table(data):
    """Store the table CRC of a version-2 image (a bytearray) in its header: for tests and tools
    that build deliberately odd files, never for repairing a damaged one."""
    n = struct.unpack_from("<I", data, 12)[0]
    struct.pack_into("<I", data, TABLE_CRC_OFFSET, _table_crc(data, n))
    return data


def check_schema(sections, where="<sections>", require=True):
    """Check dtype, shape and counts of the known sections (and, with require, that the required
    ones are present).  Unknown sections are not looked at.  Raises FormatError."""
    for name, (code, spec, required) in SCHEMA.items():
        if name not in sections:
            if required and require:
                raise _err(where, f"required section '{name}' is missing")
            continue
        a = sections[name]
        ok = a.dtype == DTYPE_CODES[code] and a.ndim == len(spec)
        if ok:
            ok = all(not isinstance(e, int) or a.shape[d] == e for d, e in enumerate(spec))
        if not ok:
            raise _err(where, f"has dtype {_DTYPE_NAME.get(_CODE_OF.get(a.dtype), str(a.dtype))} and shape "
                              f"{_shape_str(a.shape)}, expected {_want_str(code, spec)}", name)
    counts = {}
    if "grains/x" in sections:
        counts["N"] = sections["grains/x"].shape[0]
    if "history/partner" in sections:
        counts["M"] = sections["history/partner"].shape[0]
    if "profile/y" in sections:
        counts["P"] = sections["profile/y"].shape[0]
    if "N" in counts:
        counts["N+1"] = counts["N"] + 1
    for name, (code, spec, _) in SCHEMA.items():
        if name not in sections or not spec or not isinstance(spec[0], str) or spec[0] not in counts:
            continue
        got, want = sections[name].shape[0], counts[spec[0]]
        if got != want:
            ref = {"N": "'grains/x' has {} rows (one per grain)", "N+1": "'grains/x' has {} rows (offsets: one more)",
                   "M": "'history/partner' has {} entries", "P": "'profile/y' has {} points"}[spec[0]]
            raise _err(where, f"has {got} entries/rows, but " + ref.format(counts["N"] if spec[0] == "N+1" else want),
                       name)
    if counts.get("P", 0) > MAX_PROFILE_POINTS:
        raise _err(where, f"has {counts['P']} points, more than the {MAX_PROFILE_POINTS} supported", "profile/y")
    if "fluid/enabled" in sections and int(sections["fluid/enabled"]) and "fluid/grid" not in sections and require:
        raise _err(where, "required section 'fluid/grid' is missing (fluid/enabled = 1)")
    cells = [f for f in FLUID_CELL_FIELDS if f in sections]
    if cells:
        if "fluid/grid" not in sections:
            raise _err(where, "fluid cell fields are present but 'fluid/grid' is missing")
        gx, gy, gz = (int(v) for v in sections["fluid/grid"])
        for name in cells:
            want = (gz, gy, gx) + ((3,) if name == "fluid/velocity" else ())
            if tuple(sections[name].shape) != want:
                raise _err(where, f"has shape {_shape_str(sections[name].shape)}, but fluid/grid "
                                  f"[{gx},{gy},{gz}] needs {_shape_str(want)}", name)
    for a, b in (("profile/y", "profile/vx"), ("profile/vx", "profile/y"), ("history/partner", "history/offset"),
                 ("history/delta_t", "history/offset"), ("history/offset", "history/partner"),
                 ("history/offset", "history/delta_t")):
        if a in sections and b not in sections:
            raise _err(where, f"section '{a}' is present but '{b}' is missing")


def read(path, verify=True, check=True, mmap=True):
    """Read a file into {section name: numpy array} (file order).

    verify: check the CRC32 of every payload.  check: check the known sections' dtypes, shapes
    and counts and that the required ones are present (unknown sections are kept, never checked).
    mmap: return read-only views into a memory map (False: copies in memory).
    """
    where = os.fspath(path)
    try:
        size = os.path.getsize(where)
        if size == 0:
            buf = np.zeros(0, dtype=np.uint8)
        elif mmap:
            buf = np.memmap(where, dtype=np.uint8, mode="r")
        else:
            buf = np.fromfile(where, dtype=np.uint8)
    except OSError as e:
        raise _err(where, f"cannot open the file ({e.strerror or e})") from None
    if size < 8 or bytes(buf[:8]) != MAGIC:
        raise _err(where, 'not a tillsim file (it does not start with the magic bytes "TILLSIM\\0")')
    if size < FILE_HEADER.size:
        raise _err(where, f"truncated: the file ends inside its {FILE_HEADER.size}-byte header ({size} bytes)")
    _, version, n_sections, stored_table_crc, _ = FILE_HEADER.unpack_from(buf, 0)
    if version not in SUPPORTED_VERSIONS:
        raise _err(where, f"unsupported format version {version} (this reader reads versions "
                          f"{SUPPORTED_VERSIONS[0]} to {SUPPORTED_VERSIONS[-1]})")
    if version >= 2:
        # Checked before any header is interpreted, so that a damaged name, dtype, shape or length is
        # named as such; a table running past the end of the file is left to the truncation checks.
        crc = _table_crc(buf, n_sections)
        if crc is not None and crc != stored_table_crc:
            raise _err(where, f"section table checksum mismatch (stored CRC32 0x{stored_table_crc:08x}, computed "
                              f"0x{crc:08x}): a section name, dtype, shape or length is damaged")
    pos = FILE_HEADER.size
    out = {}
    prev = None
    for k in range(n_sections):
        which = f"section {k + 1} of {n_sections}"
        if size - pos < SECTION_HEADER.size:
            after = f" (after section '{prev}')" if prev else " (the first section)"
            raise _err(where, f"truncated: the file ends inside the header of {which}{after}")
        raw_name, code, ndim, crc, s0, s1, s2, s3, nbytes = SECTION_HEADER.unpack_from(buf, pos)
        pos += SECTION_HEADER.size
        nul = raw_name.find(b"\0")
        name = raw_name[:nul].decode("ascii", "replace") if nul >= 0 else ""
        if nul <= 0 or raw_name[nul:].strip(b"\0") or not _valid_name(name):
            raise _err(where, f"{which} has an invalid name (expected 1..47 printable ASCII characters, NUL-padded)")
        if name in out:
            raise _err(where, "appears twice", name)
        if code not in DTYPE_CODES:
            raise _err(where, f"unknown dtype code {code} (known: 1..7)", name)
        shape4 = (s0, s1, s2, s3)
        if ndim > MAX_DIMS:
            raise _err(where, f"has ndim {ndim} (at most {MAX_DIMS})", name)
        for d in range(ndim, MAX_DIMS):
            if shape4[d] != 0:
                raise _err(where, f"shape entry {d} is {shape4[d]} but ndim is {ndim} (unused entries must be 0)", name)
        shape = shape4[:ndim]
        dt = DTYPE_CODES[code]
        count = 1
        for e in shape:
            count *= int(e)
        if count * dt.itemsize != nbytes:
            raise _err(where, f"byte length {nbytes} does not match dtype {_DTYPE_NAME[code]} and shape "
                              f"{_shape_str(shape)}", name)
        pad = (-nbytes) % 8
        if size - pos < nbytes + pad:
            raise _err(where, f"truncated: section '{name}' needs {nbytes} payload bytes (+{pad} padding) at "
                              f"offset {pos}, but the file has only {size} bytes")
        payload = buf[pos:pos + nbytes]
        if version >= 2 and pad:
            nonzero = np.flatnonzero(np.asarray(buf[pos + nbytes:pos + nbytes + pad]))
            if len(nonzero):
                raise _err(where, f"padding byte {int(nonzero[0])} is not zero: the file is damaged", name)
        if verify:
            got = zlib.crc32(payload) & 0xFFFFFFFF
            if got != crc:
                raise _err(where, f"checksum mismatch (stored CRC32 0x{crc:08x}, computed 0x{got:08x}): "
                                  "the file is damaged", name)
        try:
            arr = payload.view(dt).reshape(shape)
        except ValueError as e:  # e.g. an empty section of shape [0, 2**62]: numpy cannot hold it
            raise _err(where, f"has shape {_shape_str(shape)}, which numpy cannot hold ({e})", name) from None
        if isinstance(arr, np.memmap):
            arr = np.asarray(arr)  # plain ndarray view, still backed by the map
        arr.flags.writeable = False
        out[name] = arr
        pos += nbytes + pad
        prev = name
    if pos != size:
        raise _err(where, f"{size - pos} unexpected bytes after the last of the {n_sections} sections "
                          "(damaged header or appended data)")
    if check:
        check_schema(out, where)
    _warn_near_misses(out, where)
    return out


def name_array(name):
    """A simulation name as the u8 array of 'meta/name'."""
    if isinstance(name, str):
        name = name.encode("ascii")
    return np.frombuffer(bytes(name), dtype=np.uint8).copy()


def get_name(sections, default="sim"):
    """The simulation name stored in 'meta/name' as a str."""
    a = sections.get("meta/name")
    return default if a is None else bytes(np.asarray(a, dtype=np.uint8)).decode("ascii", "replace")


def _as_array(name, value, where):
    """Convert a value to a little-endian contiguous array of a format dtype (exactly)."""
    if isinstance(value, (str, bytes, bytearray)):
        value = name_array(value) if isinstance(value, str) else np.frombuffer(bytes(value), dtype=np.uint8)
    a = np.asarray(value)
    if name in SCHEMA:
        target = DTYPE_CODES[SCHEMA[name][0]]
        if a.dtype != target:
            if a.dtype.kind not in "biuf":
                raise _err(where, f"cannot store dtype {a.dtype} as {_DTYPE_NAME[SCHEMA[name][0]]}", name)
            with np.errstate(all="ignore"):
                b = a.astype(target)
            same = np.array_equal(b, a, equal_nan=(a.dtype.kind == "f" and target.kind == "f"))
            if not same:
                raise _err(where, f"values of dtype {a.dtype} do not convert exactly to "
                                  f"{_DTYPE_NAME[SCHEMA[name][0]]}", name)
            a = b
    else:
        le = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
        if le not in _CODE_OF:
            raise _err(where, f"dtype {a.dtype} is not one of f64 f32 i32 u32 i64 u64 u8", name)
        a = a.astype(le, copy=False)
    if a.ndim > MAX_DIMS:
        raise _err(where, f"has {a.ndim} dimensions (at most {MAX_DIMS})", name)
    return a if a.flags.c_contiguous else a.copy(order="C")  # (ascontiguousarray makes scalars 1-d)


def write(path, sections, check=True):
    """Write {name: array-like} atomically (PATH.tmp, flush, fsync, rename).

    Known sections are converted to their format dtype when that is exact and written first, in
    canonical order; other sections follow in the dictionary's order.  check: refuse dictionaries
    whose known sections have wrong shapes or counts, or that lack a required section.
    Raises FormatError for bad input and OSError (naming the path) when writing fails.
    """
    where = os.fspath(path)
    arrays = {}
    for name, value in sections.items():
        if not isinstance(name, str) or not _valid_name(name):
            raise _err(where, f"invalid section name {name!r} (1..47 printable ASCII characters)")
        arrays[name] = _as_array(name, value, where)
    if check:
        check_schema(arrays, where)
    _warn_near_misses(arrays, where)
    order = [n for n in SCHEMA if n in arrays] + [n for n in arrays if n not in SCHEMA]
    tmp = where + ".tmp"
    try:
        with open(tmp, "wb") as f:
            payloads, headers = [], []
            for name in order:
                a = arrays[name]
                data = memoryview(a.reshape(-1)).cast("B") if a.size else b""
                shape = list(a.shape) + [0] * (MAX_DIMS - a.ndim)
                headers.append(SECTION_HEADER.pack(name.encode("ascii"), _CODE_OF[a.dtype], a.ndim,
                                                   zlib.crc32(data) & 0xFFFFFFFF, *shape, a.nbytes))
                payloads.append(data)
            table = zlib.crc32(FILE_HEADER.pack(MAGIC, VERSION, len(order), 0, 0))
            for h in headers:
                table = zlib.crc32(h, table)
            f.write(FILE_HEADER.pack(MAGIC, VERSION, len(order), table & 0xFFFFFFFF, 0))
            for h, data in zip(headers, payloads):
                f.write(h)
                f.write(data)
                f.write(b"\0" * ((-len(data) if data else 0) % 8))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, where)
    except OSError as e:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise OSError(e.errno, f"{where}: cannot write ({e.strerror or e}); no file was written under this name") \
            from None
    try:
        dfd = os.open(os.path.dirname(os.path.abspath(where)), os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass
    return where
