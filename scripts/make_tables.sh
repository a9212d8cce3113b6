#!/usr/bin/env bash
# Writes the committed results tables from finished runs in checkpoints/:
#   results/mortality.md, results/multitask.md, results/mortality_ablations.md (+ .json).
# The runs themselves come from scripts/reproduce.sh (see docs/results.md); run folders
# are <problem>-<entry>-fold<k>-seed0 (older ones without -seed0 are read too).
# --replace: each table is rebuilt from exactly these entries.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${ODEGRUD:-target/release/odegrud}
[ -x "$bin" ] || cargo build --release
models=grud,gru_mean,gru_forward,gru_simple,ode_grud,ext_ode_grud,ode_rnn,latent_ode_rnn,latent_ode_ode,latent_ode_poisson
"$bin" summarize --problem mortality --entries "$models" --out results/mortality --replace \
  --command "scripts/reproduce.sh mortality ${models//,/ } (ODE-family entries with -- --set training.epochs=25)"
"$bin" summarize --problem multitask --entries "$models" --out results/multitask --replace \
  --command "scripts/reproduce.sh multitask grud gru_mean gru_forward gru_simple; scripts/reproduce.sh multitask ode_grud ext_ode_grud ode_rnn latent_ode_rnn latent_ode_ode latent_ode_poisson -- --set training.epochs=25"
"$bin" summarize --problem mortality --entries ode_grud,ode_grud_unit,ode_grud_dopri5 --folds 0,1,2 --out results/mortality_ablations --replace \
  --command "FOLDS='0 1 2' scripts/reproduce.sh mortality ode_grud_unit ode_grud_dopri5 -- --set training.epochs=25"
