#!/usr/bin/env bash
# container-setup.sh — make podman able to build and run containers on a Debian
# bookworm VM with no image registry (only the Debian apt mirror and PyPI reachable).
#
# What it does (each step is timed; re-runs are idempotent and cached):
#   apt-packages   install podman runc netavark aardvark-dns iptables debootstrap catatonit
#                  (only what is missing; apt-get update only if something is missing)
#   config         write containers.conf + env.sh (CONTAINERS_CONF, BUILDAH_FORMAT=docker)
#   rootfs         debootstrap a minbase bookworm with python3/venv/pip from the apt mirror,
#                  add the host's local CA certificates and pip settings, pack it as a
#                  tarball in the cache dir (skipped when the tarball for the same inputs exists)
#   base-image     podman import the tarball as BASE_TAG (skipped when an image with that
#                  tag and the same cache key exists)
#   smoke          podman run BASE_TAG python3 -c ... (only when something changed, or --check)
#   compose-venv   optional (--compose-venv DIR): a venv with podman-compose from PyPI
#
# Usage:
#   container-setup.sh [--base-tag TAG] [--cache-dir DIR] [--suite SUITE] [--mirror URL]
#                      [--compose-venv DIR] [--system] [--force] [--check]
#   --system   also install the containers.conf as /etc/containers/containers.conf, so a
#              podman started without CONTAINERS_CONF gets the same settings (without it,
#              such a podman falls back to CNI, whose plugins are not installed, and fails)
#   --force    rebuild the rootfs tarball and re-import the image
#   --check    run the smoke test even when nothing changed
#   Environment variables BASE_TAG, CACHE_DIR, SUITE, MIRROR, COMPOSE_VENV do the same.
#
# Output: progress goes to stderr; the `export` lines callers need go to stdout, so
#   eval "$(./container-setup.sh)"          or   . /var/cache/zswarm-ci/env.sh
# Then build with:  podman build --pull=never --network=host -t NAME -f Dockerfile .
set -euo pipefail
set -o errtrace

BASE_TAG="${BASE_TAG:-python:3.11-slim}"
CACHE_DIR="${CACHE_DIR:-/var/cache/zswarm-ci}"
SUITE="${SUITE:-bookworm}"
MIRROR="${MIRROR:-}"
COMPOSE_VENV="${COMPOSE_VENV:-}"
FORCE=0
CHECK=0
SYSTEM_CONF=0

usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; }

while [ $# -gt 0 ]; do
    case "$1" in
        --base-tag) BASE_TAG="$2"; shift 2 ;;
        --cache-dir) CACHE_DIR="$2"; shift 2 ;;
        --suite) SUITE="$2"; shift 2 ;;
        --mirror) MIRROR="$2"; shift 2 ;;
        --compose-venv) COMPOSE_VENV="$2"; shift 2 ;;
        --system) SYSTEM_CONF=1; shift ;;
        --force) FORCE=1; shift ;;
        --check) CHECK=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "container-setup: unknown argument: $1 (see --help)" >&2; exit 2 ;;
    esac
done

APT_PACKAGES=(podman runc netavark aardvark-dns iptables debootstrap catatonit)
# python-is-python3: `python` on PATH, as in the python:3.x-slim images (Debian has only python3)
ROOTFS_INCLUDE="python3,python3-venv,python3-pip,python-is-python3,ca-certificates"
CONF="$CACHE_DIR/containers.conf"
ENV_FILE="$CACHE_DIR/env.sh"
ARCH="$(dpkg --print-architecture)"
CHANGED=0
CURRENT_STEP="init"
STEP_START=$SECONDS
TMP_ROOTFS=""

log() { echo "container-setup: $*" >&2; }

on_error() {
    local rc=$? line=$1
    trap - ERR
    log "FAILED in step '$CURRENT_STEP' (exit $rc at line $line: $BASH_COMMAND) after $((SECONDS - STEP_START)) s"
    exit "$rc"
}
trap 'on_error $LINENO' ERR

cleanup() {
    if [ -n "$TMP_ROOTFS" ] && [ -d "$TMP_ROOTFS" ]; then
        # debootstrap mounts proc/sys inside the target; never rm -rf through a live mount
        local m
        for m in $(awk -v r="$TMP_ROOTFS" 'index($2, r) == 1 {print $2}' /proc/mounts | sort -r); do
            umount -l "$m" 2>/dev/null || true
        done
        rm -rf --one-file-system "$TMP_ROOTFS"
    fi
}
trap cleanup EXIT

elapsed() { awk -v a="$1" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.1f", b - a }'; }

step() {   # step NAME FUNCTION
    CURRENT_STEP="$1"
    STEP_START=$SECONDS
    local t0=$EPOCHREALTIME
    log "step $1: start"
    "$2"
    log "step $1: $(elapsed "$t0") s${STEP_NOTE:+ ($STEP_NOTE)}"
    STEP_NOTE=""
}
STEP_NOTE=""

# ---------------------------------------------------------------------------
step_apt() {
    local missing=() p
    for p in "${APT_PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    if [ ${#missing[@]} -eq 0 ]; then STEP_NOTE="all present, skipped"; return 0; fi
    log "installing: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    CHANGED=1
    STEP_NOTE="installed ${missing[*]}"
}

# ---------------------------------------------------------------------------
write_if_changed() {   # write_if_changed PATH  (content on stdin)
    local tmp; tmp="$(mktemp "$1.XXXXXX")"
    cat > "$tmp"
    if [ -f "$1" ] && cmp -s "$tmp" "$1"; then rm -f "$tmp"; return 1; fi
    chmod 644 "$tmp"; mv -f "$tmp" "$1"; return 0
}

step_config() {
    mkdir -p "$CACHE_DIR"
    local wrote=""
    # Hard nofile limit is 20000 and root lacks CAP_SYS_RESOURCE: podman's default
    # (1048576) cannot be set. crun refuses the hybrid cgroup layout, runc works.
    # No systemd: cgroupfs + file events. CNI has no DNS for service names: netavark.
    if write_if_changed "$CONF" <<'EOF'
# written by container-setup.sh
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]

[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
events_logger = "file"

[network]
network_backend = "netavark"
EOF
    then wrote="containers.conf"; CHANGED=1; fi
    if write_if_changed "$ENV_FILE" <<EOF
# written by container-setup.sh; source it before calling podman / podman-compose
export CONTAINERS_CONF=$CONF
export BUILDAH_FORMAT=docker
EOF
    then wrote="${wrote:+$wrote, }env.sh"; fi
    if [ "$SYSTEM_CONF" -eq 1 ]; then
        local sys_conf=/etc/containers/containers.conf
        if [ -f "$sys_conf" ] && ! head -n 1 "$sys_conf" | grep -q 'container-setup.sh'; then
            log "$sys_conf exists and was not written by this script; leaving it alone"
        else
            mkdir -p /etc/containers
            if write_if_changed "$sys_conf" < "$CONF"; then wrote="${wrote:+$wrote, }$sys_conf"; fi
        fi
    fi
    export CONTAINERS_CONF="$CONF" BUILDAH_FORMAT=docker
    # A host that ran podman with another network backend keeps it in its db: catch that.
    local backend
    backend="$(podman info --format '{{.Host.NetworkBackend}}' 2>/dev/null || true)"
    if [ -n "$backend" ] && [ "$backend" != "netavark" ]; then
        log "podman reports network backend '$backend' (storage was initialised with it); run 'podman system reset -f' to switch to netavark"
        return 1
    fi
    STEP_NOTE="${wrote:-unchanged}"
}

# ---------------------------------------------------------------------------
detect_mirror() {
    [ -n "$MIRROR" ] && return 0
    # deb822 *.sources first, then one-line *.list; only files apt itself reads
    local f
    for f in /etc/apt/sources.list.d/*.sources; do
        [ -f "$f" ] || continue
        MIRROR="$(awk -v suite="$SUITE" '
            BEGIN { RS = ""; FS = "\n" }
            {
                uris = ""; suites = ""; comps = ""; types = ""
                for (i = 1; i <= NF; i++) {
                    if ($i ~ /^URIs:/)       { uris = $i;   sub(/^URIs:[ \t]*/, "", uris) }
                    if ($i ~ /^Suites:/)     { suites = " " $i " " }
                    if ($i ~ /^Components:/) { comps = " " $i " " }
                    if ($i ~ /^Types:/)      { types = " " $i " " }
                }
                if (types ~ /[ \t]deb[ \t]/ && suites ~ ("[ \t]" suite "[ \t]") && comps ~ /[ \t]main[ \t]/) {
                    split(uris, u, /[ \t]+/); print u[1]; exit
                }
            }' "$f")"
        [ -n "$MIRROR" ] && return 0
    done
    for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
        [ -f "$f" ] || continue
        MIRROR="$(awk -v suite="$SUITE" '
            $1 == "deb" {
                i = 2; if ($i ~ /^\[/) { while ($i !~ /\]$/) i++; i++ }
                if ($(i+1) == suite) { for (j = i+2; j <= NF; j++) if ($j == "main") { print $i; exit } }
            }' "$f")"
        [ -n "$MIRROR" ] && return 0
    done
    log "no apt source for suite '$SUITE' (component main) in /etc/apt/sources.list*; pass --mirror URL"
    return 1
}

# pip settings for the image: the host's (pip config list + PIP_* env), less anything
# that points at the host's disk (file:// indexes, local find-links, constraint files),
# plus cert = the image's CA bundle.
make_pip_conf() {
    local pybin="" raw=""
    for pybin in python3 python; do command -v "$pybin" >/dev/null 2>&1 && break; pybin=""; done
    if [ -n "$pybin" ]; then
        raw="$("$pybin" -m pip config list 2>/dev/null || true)"
    fi
    PIP_RAW="$raw" "${pybin:-false}" - <<'PY' 2>/dev/null || printf '[global]\ncert = /etc/ssl/certs/ca-certificates.crt\n'
import os, re
keep = {"index-url", "extra-index-url", "trusted-host", "timeout", "default-timeout",
        "retries", "proxy", "disable-pip-version-check", "find-links", "prefer-binary",
        "only-binary", "no-binary"}
def remote(v):
    parts = [p for p in v.split() if not (p.startswith("file:") or p.startswith("/") or p.startswith("."))]
    return " ".join(parts)
out = {}
for line in os.environ.get("PIP_RAW", "").splitlines():
    m = re.match(r"^([^.]*)\.([^=]+)='(.*)'$", line)
    if not m:
        continue
    key = m.group(2)
    if key == "timeout":
        key = "default-timeout"
    if key in keep:
        out[key] = m.group(3)
for k, v in os.environ.items():
    if k.startswith("PIP_"):
        key = k[4:].lower().replace("_", "-")
        if key == "timeout":
            key = "default-timeout"
        if key in keep:
            out[key] = v
if "index-url" not in out and "PIP_INDEX_URL" in os.environ:
    out["index-url"] = os.environ["PIP_INDEX_URL"]
print("[global]")
print("cert = /etc/ssl/certs/ca-certificates.crt")
for k in sorted(out):
    v = remote(out[k]) if k in ("index-url", "extra-index-url", "find-links") else out[k]
    if v:
        print(f"{k} = {v}")
PY
}

local_ca_files() {   # the host's extra CAs (what update-ca-certificates adds from /usr/local)
    [ -d /usr/local/share/ca-certificates ] || return 0
    find /usr/local/share/ca-certificates -type f -name '*.crt' | LC_ALL=C sort
}

compute_key() {
    {
        echo "suite=$SUITE arch=$ARCH include=$ROOTFS_INCLUDE recipe=3"
        printf '%s\n' "$PIP_CONF_CONTENT"
        local f; while IFS= read -r f; do echo "$f"; cat "$f"; done < <(local_ca_files)
    } | sha256sum | cut -c1-12
}

step_rootfs() {
    detect_mirror
    PIP_CONF_CONTENT="$(make_pip_conf)"
    KEY="$(compute_key)"
    TARBALL="$CACHE_DIR/rootfs-$SUITE-$ARCH-$KEY.tar"
    if [ -s "$TARBALL" ] && [ "$FORCE" -eq 0 ]; then
        STEP_NOTE="cached $(basename "$TARBALL")"; return 0
    fi
    if image_is_current && [ "$FORCE" -eq 0 ]; then
        STEP_NOTE="image $BASE_TAG already has key $KEY, tarball not needed"; return 0
    fi
    log "debootstrap $SUITE from $MIRROR (minbase + $ROOTFS_INCLUDE)"
    TMP_ROOTFS="$(mktemp -d "$CACHE_DIR/rootfs.XXXXXX")"
    local dlog="$CACHE_DIR/debootstrap.log"
    if ! debootstrap --variant=minbase --include="$ROOTFS_INCLUDE" "$SUITE" "$TMP_ROOTFS" "$MIRROR" >"$dlog" 2>&1; then
        log "debootstrap failed; last lines of $dlog:"; tail -n 15 "$dlog" >&2
        [ -f "$TMP_ROOTFS/debootstrap/debootstrap.log" ] && tail -n 15 "$TMP_ROOTFS/debootstrap/debootstrap.log" >&2
        return 1
    fi
    local r="$TMP_ROOTFS"
    # pip may install into the system python, as in the python:3.x images
    rm -f "$r"/usr/lib/python3*/EXTERNALLY-MANAGED
    # the host's trust (a TLS-intercepting egress proxy's CA among them)
    local f n=0
    mkdir -p "$r/usr/local/share/ca-certificates"
    while IFS= read -r f; do
        cp "$f" "$r/usr/local/share/ca-certificates/"; n=$((n + 1))
    done < <(local_ca_files)
    chroot "$r" /usr/sbin/update-ca-certificates --fresh >/dev/null 2>&1
    printf '%s\n' "$PIP_CONF_CONTENT" > "$r/etc/pip.conf"
    # apt inside the image: the same mirror (debootstrap wrote only the main suite)
    printf 'deb %s %s main\n' "$MIRROR" "$SUITE" > "$r/etc/apt/sources.list"
    # things podman provides at run time, and download caches
    rm -f "$r/etc/hostname" "$r/etc/machine-id"
    : > "$r/etc/resolv.conf"
    rm -rf "$r"/var/cache/apt/archives/*.deb "$r"/var/lib/apt/lists/* "$r"/tmp/* "$r"/var/log/*.log \
        "$r"/root/.cache
    # minbase leaves debootstrap's own mounts unmounted; make sure before packing
    if awk -v r="$r" 'index($2, r) == 1 {found=1} END {exit !found}' /proc/mounts; then
        log "mounts still active under $r"; return 1
    fi
    log "packing rootfs ($n local CA file(s) added)"
    tar --numeric-owner -C "$r" -cf "$TARBALL.part" .
    mv -f "$TARBALL.part" "$TARBALL"
    # older tarballs for other keys
    find "$CACHE_DIR" -maxdepth 1 -name "rootfs-$SUITE-$ARCH-*.tar" ! -name "$(basename "$TARBALL")" -delete
    rm -rf --one-file-system "$TMP_ROOTFS"; TMP_ROOTFS=""
    CHANGED=1
    STEP_NOTE="$(du -h "$TARBALL" | cut -f1) $(basename "$TARBALL")"
}

# ---------------------------------------------------------------------------
image_is_current() {
    local have
    have="$(podman image inspect --format '{{index .Labels "zswarm.ci.rootfs-key"}}' "$BASE_TAG" 2>/dev/null || true)"
    [ "$have" = "$KEY" ]
}

step_image() {
    if image_is_current && [ "$FORCE" -eq 0 ]; then
        STEP_NOTE="$BASE_TAG present with key $KEY, skipped"; return 0
    fi
    [ -s "$TARBALL" ] || { log "no rootfs tarball $TARBALL"; return 1; }
    local id
    id="$(podman import \
        --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'ENV LANG=C.UTF-8' \
        --change 'CMD ["python3"]' \
        --change "LABEL zswarm.ci.rootfs-key=$KEY" \
        --change "LABEL zswarm.ci.suite=$SUITE" \
        --message "debootstrap $SUITE minbase + python3 (container-setup.sh)" \
        "$TARBALL" 2>/dev/null | tail -n 1)"
    podman tag "$id" "$BASE_TAG"
    CHANGED=1
    id="${id#sha256:}"; STEP_NOTE="$BASE_TAG = ${id:0:12}"
}

step_smoke() {
    if [ "$CHANGED" -eq 0 ] && [ "$CHECK" -eq 0 ]; then STEP_NOTE="nothing changed, skipped"; return 0; fi
    local out
    out="$(podman run --rm --pull=never "$BASE_TAG" \
        python -c 'import ssl, sys, venv, pip; print(sys.version.split()[0], pip.__version__)')"
    STEP_NOTE="python/pip in image: $out"
}

step_compose_venv() {
    if [ -x "$COMPOSE_VENV/bin/podman-compose" ]; then
        STEP_NOTE="$("$COMPOSE_VENV/bin/podman-compose" --version 2>/dev/null | grep -i 'podman-compose' | head -n1), skipped"
        return 0
    fi
    local py=""
    for py in /usr/bin/python3 python3; do command -v "$py" >/dev/null 2>&1 && "$py" -c 'import venv, ensurepip' 2>/dev/null && break; py=""; done
    [ -n "$py" ] || { log "no python3 with venv/ensurepip on the host (apt-get install python3-venv)"; return 1; }
    "$py" -m venv "$COMPOSE_VENV"
    "$COMPOSE_VENV/bin/pip" install -q podman-compose
    STEP_NOTE="$("$COMPOSE_VENV/bin/podman-compose" --version 2>/dev/null | grep -i 'podman-compose' | head -n1)"
}

# ---------------------------------------------------------------------------
[ "$(id -u)" -eq 0 ] || { log "must run as root"; exit 1; }
mkdir -p "$CACHE_DIR"
exec 9>"$CACHE_DIR/.lock"
flock 9   # one setup at a time (a CI run and a developer on the same machine)
TOTAL_START=$EPOCHREALTIME
KEY=""; TARBALL=""; PIP_CONF_CONTENT=""

step apt-packages step_apt
step config step_config
step rootfs step_rootfs
step base-image step_image
step smoke step_smoke
[ -n "$COMPOSE_VENV" ] && step compose-venv step_compose_venv
CURRENT_STEP="done"
log "all steps: $(elapsed "$TOTAL_START") s; podman $(podman version --format '{{.Client.Version}}'), base image $BASE_TAG (key $KEY)"
log "env for callers (also in $ENV_FILE):"
cat "$ENV_FILE" | grep '^export'
