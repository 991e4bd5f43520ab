#!/usr/bin/env bash
# Make sure an LLVM >= 17 shared library is there for drjit's llvm_* variants.
# drjit 1.5 aborts the whole process with Debian 12's default LLVM 15 (AVX-512 machines) and
# refuses LLVM 14; Debian's libllvm19 works. Installs it when root and apt-get are available,
# otherwise warns: the renderer then falls back to scalar_rgb by itself.
set -u
have_new_llvm() {
  for f in /usr/lib/*/libLLVM*.so* /usr/lib/libLLVM*.so* /usr/lib/llvm-*/lib/libLLVM*.so*; do
    [ -e "$f" ] || continue
    v=$(basename "$f" | sed -E 's/^libLLVM[-.]?(so\.)?([0-9]+).*/\2/')
    case "$v" in ''|*[!0-9]*) continue ;; esac
    [ "$v" -ge 17 ] && return 0
  done
  return 1
}
if have_new_llvm; then
  echo "llvm: a libLLVM >= 17 is installed"
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "llvm: installing libllvm19 (drjit needs LLVM >= 17)"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -qq libllvm19 >/dev/null 2>&1 || {
    apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq libllvm19 >/dev/null 2>&1
  }
fi
if have_new_llvm; then
  echo "llvm: libllvm19 installed"
else
  echo "llvm: WARNING: no LLVM >= 17 found; renders will fall back to the scalar_rgb variant" >&2
fi
exit 0
