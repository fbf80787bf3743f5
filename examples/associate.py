"""Data association with unknown correspondences (paper V): a dataset's landmark ids are ignored,
and every landmark measurement is associated online, by nearest neighbour or maximum likelihood.

Run: python examples/associate.py [--dataset datasets/victoriaPark.txt] [--mode ml] [--plot prefix]
     python examples/associate.py --stream   (the same through isam.Stream, record by record)

Prints the association's statistics (landmarks created, measurements associated and rejected,
agreement with the file's ids) next to the known-id run, and (with --plot) saves the map of the
landmarks association created over the file's.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import isam

HERE = os.path.dirname(os.path.abspath(__file__))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dataset", default=os.path.join(HERE, "..", "datasets", "victoriaPark.txt"))
    parser.add_argument("--mode", default="ml", choices=["nn", "ml", "ml-exact", "ml-full"])
    parser.add_argument("--gate", type=float, default=0.99)
    parser.add_argument("--covariance-scale", type=float, default=1.0)
    parser.add_argument("--stream", action="store_true", help="feed the file line by line through isam.Stream")
    parser.add_argument("--plot", help="save a PNG with this prefix")
    args = parser.parse_args()

    known = isam.run(args.dataset)
    if args.stream:
        stream = isam.Stream(associate=args.mode, gate=args.gate, covariance_scale=args.covariance_scale)
        decisions = []
        with open(args.dataset) as f:
            for line in f:
                for step in stream.push(line.rstrip("\n")):
                    decisions.extend(step["associations"])
        last, summary = stream.finish()
        if last is not None:
            decisions.extend(last["associations"])
        created = sum(1 for d in decisions if d[2] == "confirmed")
        print(f"stream ({args.mode}): {summary['steps']} steps, {created} landmarks confirmed, "
              f"{sum(1 for d in decisions if d[2] == 'rejected')} rejected on arrival, chi2 {summary['chi2']:.1f}")
        return

    result = isam.run(args.dataset, associate=args.mode, gate=args.gate, covariance_scale=args.covariance_scale)
    s, k = result.stats, known.stats
    print(f"{args.mode}: {s['landmarks']} landmarks (the file has {k['landmarks']}), {s['associated']} associated, "
          f"{s['rejected']} rejected, agreement with the file's ids {s['association_agreement']:.3f}")
    print(f"time {s['total_seconds']:.2f} s vs {k['total_seconds']:.2f} s with known ids "
          f"({s['total_seconds'] / k['total_seconds']:.2f}x); normalized chi2 {s['normalized_chi2']:.4f} vs {k['normalized_chi2']:.4f}")
    if args.plot:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8, 8))
        for r, style, label in [(known, "k.", "file's ids"), (result, "r+", f"associated ({args.mode})")]:
            p, lm = r.poses(), r.landmarks()
            ax.plot(p[:, 0], p[:, 1], "-", lw=0.5, color=style[0], alpha=0.5)
            if len(lm):
                ax.plot(lm[:, 0], lm[:, 1], style, ms=5, label=f"{label}: {len(lm)} landmarks")
        ax.set_aspect("equal")
        ax.legend()
        fig.savefig(f"{args.plot}_association.png", dpi=120)
        print(f"wrote {args.plot}_association.png")


if __name__ == "__main__":
    main()
