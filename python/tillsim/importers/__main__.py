"""python -m tillsim.importers {sphere,lammps} FILE -o input/NAME.bin [--t-end S --file-dt S]"""
import argparse
import sys
import warnings

from . import ImportFormatError, from_lammps_data, from_sphere


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m tillsim.importers",
                                 description="Write a tillsim input file from a sphere .bin or a LAMMPS data file.")
    ap.add_argument("kind", choices=("sphere", "lammps"))
    ap.add_argument("file")
    ap.add_argument("-o", "--output", required=True, help="the tillsim input to write, e.g. input/NAME.bin")
    ap.add_argument("--name", default=None, help="simulation name (default: the output file's stem)")
    ap.add_argument("--t-end", type=float, default=None, help="end time (s; sphere: default the file's)")
    ap.add_argument("--file-dt", type=float, default=None, help="snapshot interval (s)")
    ap.add_argument("--no-periodic", action="store_true", help="lammps: x and y not periodic")
    args = ap.parse_args(argv)
    import os
    name = args.name or os.path.splitext(os.path.basename(args.output))[0]
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            if args.kind == "sphere":
                sim = from_sphere(args.file, name)
            else:
                sim = from_lammps_data(args.file, name, (False, False) if args.no_periodic else None)
        for w in seen:
            print(f"warning: {w.message}", file=sys.stderr)
        if args.t_end is not None or args.file_dt is not None or sim.t_end is None:
            if args.t_end is None or args.file_dt is None:
                raise ValueError("t_end: give --t-end and --file-dt (the file holds no run length)")
            sim.set_time(t_end=args.t_end, file_dt=args.file_dt)
        print(sim.write(args.output))
    except (ImportFormatError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
