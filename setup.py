"""Build the native LBP sweep (pgse_torch/_sweep.c: _sweep_impl.h for any CPU, and again for AVX2 in
_sweep_avx2.c, chosen at run time), the nearest-neighbour pass (pgse_torch/_nearest.c), the exact
geodesic solver (pgse_torch/_geodesic.c) and the mesh code's loops (pgse_torch/mesh/_native.c);
everything else is in pyproject.toml.

The extensions are optional: without a C compiler the install still succeeds and the matcher
runs the (bit-identical, slower) torch and numpy code, and pygeodesic's exact geodesics (the
same distances to rounding, about three times slower at 3,000 vertices).
"""

import sys

from setuptools import Extension, setup

if sys.platform == "win32":
    args, link = ["/O2", "/fp:precise"], []
else:
    # no floating-point contraction: the sweep must round exactly like torch's eager kernel
    args, link = ["-O3", "-ffp-contract=off", "-fno-trapping-math", "-pthread", "-Wno-psabi"], ["-pthread"]

setup(ext_modules=[Extension("pgse_torch._sweep_native", ["pgse_torch/_sweep.c", "pgse_torch/_sweep_avx2.c"],
                             depends=["pgse_torch/_sweep_impl.h", "pgse_torch/_cpu.h"], extra_compile_args=args, extra_link_args=link,
                             optional=True),
                   Extension("pgse_torch._nearest_native", ["pgse_torch/_nearest.c"], depends=["pgse_torch/_cpu.h"], extra_compile_args=args,
                             extra_link_args=link, optional=True),
                   Extension("pgse_torch._geodesic_native", ["pgse_torch/_geodesic.c"], extra_compile_args=args,
                             extra_link_args=link, optional=True),
                   Extension("pgse_torch.mesh._mesh_native", ["pgse_torch/mesh/_native.c"],
                             extra_compile_args=args, extra_link_args=link, optional=True)])
