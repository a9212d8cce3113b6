# Shared by the scripts: sourced from the repository root.

# PHYSIONET_DIR defaults to ../shared/data/physionet2012 when that folder exists.
if [ -z "${PHYSIONET_DIR:-}" ] && [ -d ../shared/data/physionet2012 ]; then
  PHYSIONET_DIR=$(cd ../shared/data/physionet2012 && pwd)
  export PHYSIONET_DIR
fi
