#!/usr/bin/env python3
"""A simulated 3D pose graph of any size, like sphere2500 (Kümmerle's sphere world), as iSAM text.

The 3D scale problem of issue 14: `python3 bench/sphere_world.py --rings 100 --per-ring 100
--out /tmp/sphere10000.txt` writes 10 000 poses. Needs only the Python standard library.

The robot drives `--rings` latitude rings of a sphere of radius `--radius` (default: the per-ring
spacing of sphere2500, 1 m between neighbours), `--per-ring` poses each, from the south pole up,
heading along the ring with its z axis along the outward normal. Edges:
  * odometry between consecutive poses (also from the last pose of a ring to the first of the next);
  * a loop closure from each pose to the pose at the same index on the ring below (every pose
    after the first ring), as in sphere2500.

Measurements are the true relative pose x_i⁻¹ x_j perturbed by noise: translation N(0, σ_t² I),
rotation by exp of N(0, σ_r² I) in the measurement's frame, with σ_t = 0.1 m and σ_r = 0.01 rad
(sphere2500's square-root information 10 and 100; written with S = diag(1/σ_t x3, 1/σ_r x3)).
Record: `EDGE3 i j x y z roll pitch yaw` + the 21 numbers of S (upper triangle, row first), the
rotation as Rz(yaw) Ry(pitch) Rx(roll), the convention of `crates/isam/src/io/isam_text.rs`.
The same seed gives the same bytes.
"""
import argparse
import math
import random


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def mat_vec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def exp_so3(w):
    """Rodrigues' formula."""
    theta = math.sqrt(sum(x * x for x in w))
    k = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
    if theta < 1e-12:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / (theta * theta)
    k2 = mat_mul(k, k)
    return [[(1.0 if i == j else 0.0) + a * k[i][j] + b * k2[i][j] for j in range(3)] for i in range(3)]


def to_euler(r):
    """(roll, pitch, yaw) with r = Rz(yaw) Ry(pitch) Rx(roll)."""
    pitch = math.atan2(-r[2][0], math.hypot(r[0][0], r[1][0]))
    yaw = math.atan2(r[1][0], r[0][0])
    roll = math.atan2(r[2][1], r[2][2])
    return roll, pitch, yaw


def sphere_poses(rings, per_ring, radius):
    """(R, t) of every pose, ring by ring from the south pole up (the poles themselves excluded)."""
    poses = []
    for ring in range(rings):
        lat = -math.pi / 2 + math.pi * (ring + 1) / (rings + 1)
        for k in range(per_ring):
            lon = 2 * math.pi * k / per_ring
            normal = [math.cos(lat) * math.cos(lon), math.cos(lat) * math.sin(lon), math.sin(lat)]
            heading = [-math.sin(lon), math.cos(lon), 0.0]  # east, along the ring
            side = [normal[1] * heading[2] - normal[2] * heading[1],
                    normal[2] * heading[0] - normal[0] * heading[2],
                    normal[0] * heading[1] - normal[1] * heading[0]]  # z × x = y
            rot = [[heading[i], side[i], normal[i]] for i in range(3)]  # columns x, y, z
            poses.append((rot, [radius * x for x in normal]))
    return poses


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--rings', type=int, default=100)
    ap.add_argument('--per-ring', type=int, default=100)
    ap.add_argument('--radius', type=float, default=0.0, help='default: per_ring / (2 pi) (1 m between neighbours on the equator)')
    ap.add_argument('--sigma-t', type=float, default=0.1)
    ap.add_argument('--sigma-r', type=float, default=0.01)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--out', required=True)
    args = ap.parse_args()
    if args.rings < 2 or args.per_ring < 3 or args.sigma_t <= 0 or args.sigma_r <= 0:
        ap.error('need at least 2 rings of 3 poses and positive sigmas')
    radius = args.radius or args.per_ring / (2 * math.pi)
    rng = random.Random(args.seed)
    poses = sphere_poses(args.rings, args.per_ring, radius)
    # pose 0 at the origin with identity rotation (the readers' gauge prior): express all in its frame
    r0, t0 = poses[0]
    r0t = transpose(r0)
    poses = [(mat_mul(r0t, r), mat_vec(r0t, [t[i] - t0[i] for i in range(3)])) for r, t in poses]
    s = [1 / args.sigma_t] * 3 + [1 / args.sigma_r] * 3
    sqrt_info = ' '.join('%g' % (s[i] if i == j else 0.0) for i in range(6) for j in range(i, 6))

    def edge(i, j):
        ri, ti = poses[i]
        rj, tj = poses[j]
        rit = transpose(ri)
        r_rel = mat_mul(rit, rj)
        t_rel = mat_vec(rit, [tj[k] - ti[k] for k in range(3)])
        t_z = [t_rel[k] + rng.gauss(0.0, args.sigma_t) for k in range(3)]
        r_z = mat_mul(r_rel, exp_so3([rng.gauss(0.0, args.sigma_r) for _ in range(3)]))
        roll, pitch, yaw = to_euler(r_z)
        return 'EDGE3 %d %d %.6f %.6f %.6f %.6f %.6f %.6f %s' % (i, j, t_z[0], t_z[1], t_z[2], roll, pitch, yaw, sqrt_info)

    lines = []
    for j in range(1, len(poses)):
        lines.append(edge(j - 1, j))
        if j >= args.per_ring:
            lines.append(edge(j - args.per_ring, j))
    with open(args.out, 'w') as f:
        f.write('\n'.join(lines) + '\n')
    print('%s: %d poses, %d edges (%d loop closures)' % (args.out, len(poses), len(lines), len(lines) - (len(poses) - 1)))


if __name__ == '__main__':
    main()
