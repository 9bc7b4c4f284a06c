"""The one compiled part of onnverify: four kernels of the structured CPL
(``onnverify._internal._compiled``; the prepared frame, the grounded Laplacian's assembly, the
residual check's pass over ``C``, the fundamental cycles).

It is optional. Where no C compiler is available the build warns and goes on, and the numpy
paths answer instead, with the same numbers (``docs/benchmarks.md``, "Compiled kernels").
Everything else about the package is declared in ``pyproject.toml``.
"""

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class _build_ext(build_ext):
    """Compile without floating-point contraction (no fused multiply-add: each product and sum
    rounded as numpy rounds it, so the kernels give the numpy paths' numbers) and
    without fast-math, on compilers that take GCC's flags."""

    def build_extensions(self) -> None:
        if self.compiler.compiler_type in ("unix", "mingw32", "cygwin"):
            for ext in self.extensions:
                ext.extra_compile_args = ["-O3", "-ffp-contract=off", "-fno-fast-math",
                                          "-std=c99", *ext.extra_compile_args]
        elif self.compiler.compiler_type == "msvc":
            for ext in self.extensions:
                ext.extra_compile_args = ["/O2", "/fp:precise", *ext.extra_compile_args]
        super().build_extensions()


setup(
    ext_modules=[Extension("onnverify._internal._compiled", ["onnverify/_internal/_compiled.c"],
                           optional=True)],
    cmdclass={"build_ext": _build_ext},
)
