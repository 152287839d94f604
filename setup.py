"""Build of the compiled kernels (``cueing/kernels/_ckernels.c``); metadata: pyproject.toml.

``pip install -e .`` (or a wheel build) compiles the extension with the system C compiler;
``build_fmu.py`` compiles the same source with the same flags into every FMU.
"""

from setuptools import Extension, setup

#: Same flags as build_fmu.KERNEL_CFLAGS: no fused multiply-add, so both builds round alike.
KERNEL_CFLAGS = ["-O2", "-std=c99", "-ffp-contract=off"]

setup(
    ext_modules=[
        Extension(
            "cueing.kernels._ckernels",
            sources=["cueing/kernels/_ckernels.c"],
            extra_compile_args=KERNEL_CFLAGS,
            libraries=["m"],
        )
    ]
)
