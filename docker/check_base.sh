#!/usr/bin/env bash
# Checks, without Docker, the riskiest step of docker/Dockerfile.ros (the recipe for a ROS base, not
# built here; the image built here is docker/Dockerfile) on that image's own OS: debootstraps Ubuntu 24.04
# (noble, minbase, main+universe) into DIR, and in a chroot runs its non-ROS steps (apt-get
# install build-essential python3-dev python3-pip python3-numpy; pip3 install pybullet==PIN from its
# sdist with PIP_BREAK_SYSTEM_PACKAGES=1, timed), then imports pybullet (built with numpy support) and
# drops a box on a plane in DIRECT mode. It also installs the apt packages rosdep maps our package.xml
# keys to on noble (numpy, scipy, OpenCV, ...) and prints their versions, and pip-installs (--no-deps)
# the requirements.txt pins of the keys that map to pip (ros_ws/rosdep.yaml: mcap, foxglove-sdk, dask,
# numba; rosdistro's pybullet, rosbags, mcap-ros2-support), and jits a function with numba.
# What it cannot check: the ROS apt repository is not reachable here, so `rosdep install`, the ROS
# packages, `colcon build` and a run in the container stay unverified; rosdep's pip installs are
# unpinned in the image, while this installs the pins.
# Usage (root, network, ~15 min on 2 cores; not part of `make test`):
#   flock /tmp/heavy.lock docker/check_base.sh [DIR]        (DIR default /tmp/noble-root)
# MIRROR overrides the Ubuntu mirror. DIR is reused if it already holds noble.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
root=${1:-/tmp/noble-root}
mirror=${MIRROR:-http://archive.ubuntu.com/ubuntu}
# Ubuntu Archive Automatic Signing Key (2018): the key noble's Release files are signed with
ubuntu_key=F6ECB3762474EDA9D21B7022871920D1991BC93C

die() { echo "check_base.sh: $*" >&2; exit 2; }
[[ $EUID -eq 0 ]] || die "needs root (debootstrap, chroot, mount)"
[[ $# -le 1 ]] || die "usage: check_base.sh [DIR]"

pin() {  # the version requirements.txt pins for package $1
    sed -n "s/^$1==\([^ ]*\).*/\1/p" "$here/requirements.txt"
}
pybullet_pin=$(pin pybullet)
[[ -n $pybullet_pin ]] || die "requirements.txt pins no pybullet"
grep -q "pip3 install pybullet==$pybullet_pin\$" "$here/docker/Dockerfile.ros" \
    || die "docker/Dockerfile.ros does not install pybullet==$pybullet_pin (the requirements.txt pin)"

work=$(mktemp -d)
mounted=()
cleanup() {
    local i
    for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do
        umount -R "${mounted[i]}" || umount -R -l "${mounted[i]}" || true
    done
    rm -rf "$work"
}
trap cleanup EXIT

if ! grep -qs '^VERSION_CODENAME=noble$' "$root/etc/os-release"; then
    command -v debootstrap >/dev/null || { apt-get update && apt-get install -y debootstrap; }
    keyring=/usr/share/keyrings/ubuntu-archive-keyring.gpg
    if [[ ! -s $keyring ]]; then
        # Debian has no ubuntu-keyring package: take noble's from the mirror and keep only the key
        # whose fingerprint is above (a fingerprint cannot be forged, so the mirror is not trusted)
        deb=$(curl -fsS "$mirror/dists/noble/main/binary-amd64/Packages.gz" | gzip -dc \
            | awk '/^Package: ubuntu-keyring$/ {f = 1} f && !d && /^Filename:/ {print $2; d = 1}')
        [[ -n $deb ]] || die "no ubuntu-keyring in $mirror noble main"
        curl -fsS -o "$work/keyring.deb" "$mirror/$deb"
        dpkg-deb -x "$work/keyring.deb" "$work/keyring"
        keyring=$work/ubuntu-$ubuntu_key.gpg
        gpg --batch --no-default-keyring --homedir "$work" \
            --keyring "$work/keyring/usr/share/keyrings/ubuntu-archive-keyring.gpg" \
            --export "$ubuntu_key" >"$keyring"
        [[ -s $keyring ]] || die "the ubuntu-keyring package has no key $ubuntu_key"
    fi
    script=()
    # debootstrap releases older than noble have no noble script; Ubuntu's are all links to gutsy
    [[ -e /usr/share/debootstrap/scripts/noble ]] || script=(/usr/share/debootstrap/scripts/gutsy)
    start=$(date +%s)
    debootstrap --variant=minbase --components=main,universe --keyring="$keyring" \
        noble "$root" "$mirror" "${script[@]}"
    echo "check_base.sh: debootstrap $(($(date +%s) - start)) s"
fi
# the official ubuntu:noble image has updates and security too
printf 'deb %s %s main universe\n' "$mirror" noble "$mirror" noble-updates "$mirror" noble-security \
    >"$root/etc/apt/sources.list"
cp /etc/resolv.conf "$root/etc/resolv.conf"

for fs in proc sys dev; do
    mkdir -p "$root/$fs"
    case $fs in
        proc) mount -t proc proc "$root/proc" ;;
        sys) mount -t sysfs sys "$root/sys" ;;
        # /dev with /dev/pts; a slave, so that nothing mounted under it reaches the host's /dev
        dev) mount --rbind /dev "$root/dev" && mount --make-rslave "$root/dev" ;;
    esac
    mounted+=("$root/$fs")
done

in_root() {  # run $@ in the chroot with Dockerfile.ros's environment
    chroot "$root" env -i PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root \
        LANG=C.UTF-8 DEBIAN_FRONTEND=noninteractive PIP_BREAK_SYSTEM_PACKAGES=1 PIP_NO_CACHE_DIR=1 "$@"
}

# Dockerfile.ros's first RUN
in_root bash -c "apt-get update && apt-get install -y --no-install-recommends build-essential python3-dev python3-pip python3-numpy"
# the host's local CAs, where it reaches PyPI through a TLS-inspecting proxy (not a step of the image)
shopt -s nullglob
local_cas=(/usr/local/share/ca-certificates/*.crt)
shopt -u nullglob
if [[ ${#local_cas[@]} -gt 0 ]]; then
    cp "${local_cas[@]}" "$root/usr/local/share/ca-certificates/"
    in_root update-ca-certificates
fi
# its second, timed
start=$(date +%s)
in_root pip3 install "pybullet==$pybullet_pin"
echo "check_base.sh: pip3 install pybullet==$pybullet_pin $(($(date +%s) - start)) s"

in_root python3 - <<'EOF'
"""pybullet built for this Python: connect DIRECT, drop a 0.2 m box on the plane, check it rests."""
import sys

import pybullet
import pybullet_data

print(sys.version.split()[0], "pybullet API", pybullet.getAPIVersion(), "numpy", pybullet.isNumpyEnabled())
if not pybullet.isNumpyEnabled():
    sys.exit("pybullet was built without numpy: its camera images would come back as lists")
client = pybullet.connect(pybullet.DIRECT)
pybullet.setAdditionalSearchPath(pybullet_data.getDataPath())
pybullet.setGravity(0, 0, -9.81)
plane = pybullet.loadURDF("plane.urdf")
shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.1, 0.1, 0.1])
box = pybullet.createMultiBody(baseMass=1.0, baseCollisionShapeIndex=shape, basePosition=[0, 0, 1])
for _ in range(480):  # 2 s at the default 240 Hz
    pybullet.stepSimulation()
z = pybullet.getBasePositionAndOrientation(box)[0][2]
contacts = len(pybullet.getContactPoints(box, plane))
pybullet.disconnect(client)
print(f"plane {plane} box {box}: z after 2 s {z:.4f} m, {contacts} contacts")
if abs(z - 0.1) > 0.01 or contacts == 0:
    sys.exit(f"the box does not rest on the plane (z {z:.4f}, {contacts} contacts)")
EOF

# what rosdep installs from apt on noble for our package.xml keys (rosdistro's rosdep/python.yaml),
# each with the module it gives; a key noble has no candidate for fails rosdep install in the image
declare -A module=([python3-numpy]=numpy [python3-scipy]=scipy [python3-opencv]=cv2
    [python3-segno]=segno [python3-zxing-cpp]=zxingcpp [python3-matplotlib]=matplotlib [python3-yaml]=yaml
    [python3-tqdm]=tqdm [python3-websockets]=websockets [python3-hypothesis]=hypothesis [python3-pytest]=pytest)
available=()
missing=()
for key in "${!module[@]}"; do
    candidate=$(in_root apt-cache policy "$key" | awk '/Candidate:/ {print $2}')
    if [[ -n $candidate && $candidate != "(none)" ]]; then available+=("$key"); else missing+=("$key"); fi
done
in_root apt-get install -y --no-install-recommends "${available[@]}"
# shellcheck disable=SC2016  # dpkg-query's format, not shell
in_root dpkg-query -W -f 'apt ${Package} ${Version}\n' "${available[@]}"
imports=()
for key in "${available[@]}"; do imports+=("${module[$key]}"); done
in_root python3 -c "import $(IFS=,; echo "${imports[*]}"); print('check_base.sh: the apt modules import')"

# the pip keys, at the requirements.txt pins (--no-deps: the apt numpy stays; rosdep would not pin)
pip_dists=(mcap foxglove-sdk dask distributed bokeh rosbags mcap-ros2-support numba llvmlite)
pip_pkgs=()
for dist in "${pip_dists[@]}"; do
    version=$(pin "$dist")
    [[ -n $version ]] || die "requirements.txt pins no $dist"
    pip_pkgs+=("$dist==$version")
done
in_root pip3 install --no-deps "${pip_pkgs[@]}"
in_root python3 - pybullet "${pip_dists[@]}" <<'EOF2'
"""Versions of the pip-installed distributions; import the compiled ones (the others are pure Python)."""
import importlib.metadata
import sys

for dist in sys.argv[1:]:
    print(f"pip {dist} {importlib.metadata.version(dist)}")
import foxglove  # noqa: E402,F401

if "numba" in sys.argv:
    import numba
    import numpy

    @numba.njit(cache=False)
    def total(values: numpy.ndarray) -> float:
        """A jitted sum: numba compiles against this numpy."""
        acc = 0.0
        for v in values:
            acc += v
        return acc

    assert total(numpy.arange(10.0)) == 45.0
    print(f"check_base.sh: numba {numba.__version__} jits with numpy {numpy.__version__}")
print("check_base.sh: the compiled pip packages import")
EOF2
if [[ ${#missing[@]} -gt 0 ]]; then
    echo "check_base.sh: FAILED: noble has no apt candidate for rosdep key(s): ${missing[*]}" >&2
    exit 1
fi
echo "check_base.sh: ok ($root)"
