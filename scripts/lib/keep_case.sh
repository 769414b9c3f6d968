# Sourced by the long-run scripts: keep_case OUT DEST copies a finished case's small outputs
# (summary.json, forces.csv) from OUT into DEST, each through a temporary file so that DEST never
# holds a half-written result.
keep_case() {
  local out=$1 dest=$2 f
  mkdir -p "$dest"
  for f in summary.json forces.csv; do
    cp "$out/$f" "$dest/$f.tmp" && mv "$dest/$f.tmp" "$dest/$f"
  done
}
