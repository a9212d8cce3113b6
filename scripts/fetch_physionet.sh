#!/usr/bin/env bash
# Downloads the PhysioNet/Computing in Cardiology Challenge 2012 data (set-a, optionally
# set-b, and their outcomes) into DIR and verifies every file against the SHA256SUMS.txt
# that PhysioNet publishes beside them.
#
#   scripts/fetch_physionet.sh DIR            # set-a.tar.gz + Outcomes-a.txt
#   scripts/fetch_physionet.sh DIR a b        # sets a and b
#   scripts/fetch_physionet.sh --verify DIR   # only check files already in DIR
#
# Afterwards: export PHYSIONET_DIR=DIR (or pass --data-dir DIR).
# Data: https://physionet.org/content/challenge-2012/1.0.0/ , Open Data Commons Attribution
# License v1.0. Cite Silva et al., Computing in Cardiology 2012;39:245-248, and Goldberger
# et al., Circulation 2000.
set -euo pipefail

BASE_URL="${PHYSIONET_BASE_URL:-https://physionet.org/files/challenge-2012/1.0.0}"
SUMS=SHA256SUMS.txt

die() { echo "fetch_physionet.sh: error: $*" >&2; exit 1; }
usage() { sed -n '2,10p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }

verify_only=0
if [[ "${1:-}" == "--verify" ]]; then verify_only=1; shift; fi
[[ $# -ge 1 ]] || usage
[[ "$1" != "-h" && "$1" != "--help" ]] || usage
dir="$1"; shift
sets=("$@")
[[ ${#sets[@]} -gt 0 ]] || sets=(a)
for s in "${sets[@]}"; do
    [[ "$s" =~ ^[a-z]$ ]] || die "a set is one letter (a, b, c), got '$s'"
done

files=()
for s in "${sets[@]}"; do files+=("set-$s.tar.gz" "Outcomes-$s.txt"); done

if command -v sha256sum >/dev/null 2>&1; then
    sha() { sha256sum "$1" | cut -d' ' -f1; }
elif command -v shasum >/dev/null 2>&1; then
    sha() { shasum -a 256 "$1" | cut -d' ' -f1; }
else
    die "neither sha256sum nor shasum is installed"
fi

download() { # url dest
    local url="$1" dest="$2" tmp="$2.part"
    if command -v curl >/dev/null 2>&1; then
        curl --fail --location --retry 3 --connect-timeout 30 --show-error --progress-bar -o "$tmp" "$url" \
            || { rm -f "$tmp"; die "could not download $url (no network, or the file moved?)"; }
    elif command -v wget >/dev/null 2>&1; then
        wget --tries=3 --timeout=30 -q --show-progress -O "$tmp" "$url" \
            || { rm -f "$tmp"; die "could not download $url (no network, or the file moved?)"; }
    else
        die "neither curl nor wget is installed"
    fi
    mv "$tmp" "$dest"
}

mkdir -p "$dir" || die "cannot create folder $dir"

if [[ $verify_only -eq 0 ]]; then
    echo "downloading $SUMS from $BASE_URL" >&2
    download "$BASE_URL/$SUMS" "$dir/$SUMS"
    for f in "${files[@]}"; do
        if [[ -f "$dir/$f" ]]; then
            echo "$dir/$f exists; verifying instead of downloading" >&2
            continue
        fi
        echo "downloading $f" >&2
        download "$BASE_URL/$f" "$dir/$f"
    done
fi

[[ -f "$dir/$SUMS" ]] || die "$dir/$SUMS is missing (PhysioNet publishes it at $BASE_URL/$SUMS)"

failed=0
for f in "${files[@]}"; do
    [[ -f "$dir/$f" ]] || { echo "MISSING  $f" >&2; failed=1; continue; }
    # SHA256SUMS.txt lines: "<hex>  <path>" (path possibly with a leading ./ or *).
    want=$(awk -v f="$f" '{p=$2; sub(/^\*/,"",p); sub(/^\.\//,"",p); if (p==f) {print tolower($1); exit}}' "$dir/$SUMS")
    [[ -n "$want" ]] || { echo "NOSUM    $f (not listed in $SUMS)" >&2; failed=1; continue; }
    got=$(sha "$dir/$f")
    if [[ "$got" == "$want" ]]; then
        echo "OK       $f" >&2
    else
        echo "BAD      $f: sha256 $got, $SUMS says $want" >&2
        failed=1
    fi
done
[[ $failed -eq 0 ]] || die "verification failed in $dir; delete the bad files and run again"
echo "all files verified; now: export PHYSIONET_DIR=$dir" >&2
