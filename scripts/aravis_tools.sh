#!/usr/bin/env bash
# GenICam cameras through Aravis (docs/cameras/genicam.md): Debian's Aravis library and its
# GObject-introspection data, its simulated GigE Vision camera (arv-fake-gv-camera-0.8, in
# aravis-tools; the tests stream from it), and PyGObject in the venv, built from source
# against Debian's GLib (so its headers, cairo's and pkg-config).  Installs what is missing
# with apt-get and pip, as root for apt (run it with sudo otherwise).  Under CI=true a
# failure exits non-zero naming what is missing; elsewhere it says so and exits 0 (the
# GenICam tests then skip, saying how).
#
#   sudo bash scripts/aravis_tools.sh [venv]      (default: .venv of the repository)
set -uo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${1:-$root/.venv}"
say() { printf '[aravis_tools] %s\n' "$*"; }
# PyGObject 3.50 needs GLib 2.80 (Debian 12 has 2.74); 3.48 builds against it.
pygobject='PyGObject==3.48.2'
pycairo='pycairo==1.29.2'

have() {
  case "$1" in
    gir1.2-aravis-0.8) [ -f /usr/lib/x86_64-linux-gnu/girepository-1.0/Aravis-0.8.typelib ] \
      || ls /usr/lib/*/girepository-1.0/Aravis-0.8.typelib >/dev/null 2>&1 ;;
    aravis-tools) command -v arv-fake-gv-camera-0.8 >/dev/null ;;
    libgirepository1.0-dev) pkg-config --exists gobject-introspection-1.0 2>/dev/null ;;
    libcairo2-dev) pkg-config --exists cairo 2>/dev/null ;;
    pkg-config) command -v pkg-config >/dev/null ;;
  esac
}

packages=(pkg-config gir1.2-aravis-0.8 aravis-tools libgirepository1.0-dev libcairo2-dev)
missing=()
for p in "${packages[@]}"; do have "$p" || missing+=("$p"); done
# shellcheck source=scripts/apt_packages.sh
source "$root/scripts/apt_packages.sh"
apt_install aravis_tools.sh 'about 40 MB to fetch' "${missing[@]}"
still=()
for p in "${packages[@]}"; do have "$p" || still+=("$p"); done

aravis_import() {
  "$venv/bin/python" - <<'PY' 2>/dev/null
import gi
gi.require_version('Aravis', '0.8')
from gi.repository import Aravis  # noqa: F401
PY
}
if [ ${#still[@]} -eq 0 ] && ! aravis_import; then
  say "pip install $pygobject $pycairo into $venv (built from source, about 40 s)"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$pycairo" "$pygobject" \
    2>&1 | { grep -v 'is ignored: it is neither' || true; }
fi
if [ ${#still[@]} -eq 0 ] && aravis_import; then
  say "Aravis 0.8 imports in $venv; arv-fake-gv-camera-0.8 present"
  exit 0
fi
why="${still[*]:-PyGObject (Aravis does not import in $venv)}"
if [ "${CI:-}" = true ]; then
  say "CI=true: still missing $why; failing"
  exit 1
fi
say "still missing $why: the GenICam camera source cannot be used and its tests will skip"
exit 0
