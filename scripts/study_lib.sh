# The study's run list (issue 11), shared by scripts/study.sh (local) and
# scripts/study_slurm.sh (a Slurm job array), so that both run exactly the same runs.
# Sourced from the repository root. THE BUDGET IS STATED HERE, once, for every run:
STUDY_EPOCHS=${STUDY_EPOCHS:-60}      # epoch cap
STUDY_PATIENCE=${STUDY_PATIENCE:-10}  # early stopping: epochs without a better validation AUROC
# (the trainer always stops early on validation AUROC and tests the best-validation checkpoint)
STUDY_FOLDS=${STUDY_FOLDS:-"0 1 2 3 4"}
STUDY_SEEDS=${STUDY_SEEDS:-"0 1 2"}
STUDY_RES_SEEDS=${STUDY_RES_SEEDS:-"0"}   # the resolution ablation: fewer seeds
STUDY_PROBLEMS=${STUDY_PROBLEMS:-"mortality multitask"}
STUDY_MODELS=${STUDY_MODELS:-"grud grud_pooled gru_mean gru_forward gru_simple ode_grud ext_ode_grud ode_rnn latent_ode_rnn latent_ode_ode latent_ode_poisson gbdt stack_grud residual_grud"}
STUDY_RES_MODELS=${STUDY_RES_MODELS:-"grud ode_grud ext_ode_grud"}
STUDY_RESOLUTIONS=${STUDY_RESOLUTIONS:-"10 1"}   # minutes; 60 is the main table's rows
STUDY_CONTROL=${STUDY_CONTROL:-"ode_grud_control"}
# Mortality rows whose config `odegrud tune` chose (issue 24; configs/mortality/*_tuned.yaml,
# the searches in results/tune/), each beside its untuned row, with the same budget.
STUDY_TUNED=${STUDY_TUNED:-"grud_tuned gbdt_tuned"}
STUDY_PARTS=${STUDY_PARTS:-"main control tuned resolution"}
# Extra `--set key=value` words for every run (the smoke run: training.max_batches_per_epoch=3).
STUDY_EXTRA_SETS=${STUDY_EXTRA_SETS:-}
# A dataset card (long-format or MEDS, an absolute path) to run the study on instead of
# PhysioNet: every run reads it (data.card), with the configs of STUDY_PROBLEMS' first
# problem; caches go to STUDY_CARD_CACHES (default: the card's folder, card-<res>min.h5).
STUDY_CARD=${STUDY_CARD:-}
STUDY_CARD_CACHES=${STUDY_CARD_CACHES:-${STUDY_CARD:+$(dirname "$STUDY_CARD")}}

study_config_of() {  # PROBLEM ENTRY -> config path
  local c
  for c in "configs/$1/$2.yaml" "configs/$1/ablations/$2.yaml"; do
    [ -f "$c" ] && { echo "$c"; return 0; }
  done
  echo "study: no config for '$2' in configs/$1/ or configs/$1/ablations/" >&2
  return 2
}

# One line per run: RUN_NAME CONFIG FOLD SEED KEY=VALUE... (words without spaces).
# With STUDY_CARD, the run reads that dataset card (long-format or MEDS) with PROBLEM's
# config, and is named card-ENTRY-... (the problem odegrud records for card runs), its
# cache beside the card's other study caches (one per resolution).
study_line() {  # PROBLEM ENTRY CONFIG FOLD SEED [KEY=VALUE...]
  local problem=$1 entry=$2 cfg=$3 fold=$4 seed=$5; shift 5
  local sets="training.epochs=$STUDY_EPOCHS training.patience=$STUDY_PATIENCE $* $STUDY_EXTRA_SETS"
  if [ -n "$STUDY_CARD" ]; then
    local res=60 kv
    for kv in "$@"; do case $kv in data.resolution_minutes=*) res=${kv#*=} ;; esac; done
    problem=card
    sets="$sets data.card=$STUDY_CARD data.problem=card data.cache=$STUDY_CARD_CACHES/card-${res}min.h5"
  fi
  echo "$problem-$entry-fold$fold-seed$seed $cfg $fold $seed" $sets
}

# Every run of the study, in a fixed order: problem (mortality first), then seed, then
# fold, then every model (and the control on mortality), so that a study stopped part
# way has every model on the same (seed, fold) pairs, which the paired table needs, and
# whole seeds for the pooled out-of-fold AUROC; the resolution ablation (mortality)
# follows the mortality runs, before the next problem.
study_all_runs() {
  local p e k s cfg done_resolution=""
  for p in $STUDY_PARTS; do
    case $p in main|control|tuned|resolution) ;; *) echo "study: unknown part '$p' (main, control, tuned, resolution)" >&2; return 2 ;; esac
  done
  if [ -n "$STUDY_CARD" ] && [ "$(echo $STUDY_PROBLEMS | wc -w)" -ne 1 ]; then
    echo "study: STUDY_CARD runs one problem's configs on the card: set STUDY_PROBLEMS to one of '$STUDY_PROBLEMS'" >&2
    return 2
  fi
  for p in $STUDY_PROBLEMS; do
    for s in $STUDY_SEEDS; do for k in $STUDY_FOLDS; do
      if study_has_part main; then
        for e in $STUDY_MODELS; do
          cfg=$(study_config_of "$p" "$e") || return 2
          study_line "$p" "$e" "$cfg" "$k" "$s"
        done
      fi
      if study_has_part control && [ "$p" = mortality ]; then
        for e in $STUDY_CONTROL; do
          cfg=$(study_config_of mortality "$e") || return 2
          study_line mortality "$e" "$cfg" "$k" "$s"
        done
      fi
      if study_has_part tuned && [ "$p" = mortality ]; then
        for e in $STUDY_TUNED; do
          cfg=$(study_config_of mortality "$e") || return 2
          study_line mortality "$e" "$cfg" "$k" "$s"
        done
      fi
    done; done
    if [ "$p" = mortality ]; then study_resolution_runs || return 2; done_resolution=1; fi
  done
  [ -n "$done_resolution" ] || study_resolution_runs
}

# The resolution ablation's runs (mortality), when STUDY_PARTS has it.
study_resolution_runs() {
  local e k s r cfg
  study_has_part resolution || return 0
  for s in $STUDY_RES_SEEDS; do for k in $STUDY_FOLDS; do for r in $STUDY_RESOLUTIONS; do for e in $STUDY_RES_MODELS; do
    cfg=$(study_config_of mortality "$e") || return 2
    study_line mortality "${e}_res${r}min" "$cfg" "$k" "$s" "data.resolution_minutes=$r"
  done; done; done; done
}

# Whether STUDY_PARTS names PART.
study_has_part() {  # PART
  [[ " $STUDY_PARTS " == *" $1 "* ]]
}

# The runs not finished yet: what both runners start. A run is finished when its run
# folder has a summary.json (OUT/RUN/summary.json), or when its committed record
# (RECORDS/<problem>/<entry>/fold<k>-seed<s>/summary.json) was trained by a clean
# commit whose model, data, solver and training code equals HEAD's (the paths of
# src/study/staleness.rs, and the numeric crates locked in Cargo.lock), so that a later session without the run folders goes on
# from the committed records instead of training everything again. The adjoint-only files
# (study_is_adjoint_only, src/study/staleness.rs's is_adjoint_only) do not count for a run
# trained without model.solver.adjoint, which never executes them.
STUDY_CODE_PATHS="src/models src/data src/ode src/train src/util"
study_is_adjoint_only() {  # PATH
  [[ $1 =~ ^src/ode/adjoint[^/]*\.rs$ || $1 =~ ^src/models/.*_adjoint\.rs$ ]]
}
# The locked crates whose version can change a run's numbers (src/study/code_change.rs's
# is_numeric_crate): another version of one in Cargo.lock makes a record stale too.
study_is_numeric_crate() {  # NAME
  [[ $1 =~ ^(candle-.*|gemm|gemm-.*|pulp|half|lightgbm3.*)$ ]]
}
# "name version" of each numeric crate locked at COMMIT, sorted (nothing without a lock).
study_numeric_locks() {  # COMMIT
  local key value name=""
  while read -r key _ value; do
    value=${value//\"/}
    case $key in
      name) name=$value ;;
      version) [ -n "$name" ] && study_is_numeric_crate "$name" && echo "$name $value"; name="" ;;
    esac
  done < <(git show "$1:Cargo.lock" 2>/dev/null) | sort
}
study_pending_runs() {  # OUT RECORDS
  local line run
  study_all_runs | while read -r line; do
    run=${line%% *}
    study_out_run_is_current "$1" "$run" && continue
    study_record_is_current "$2" "$run" && continue
    echo "$line"
  done
}

# Whether OUT/RUN is a finished run trained by a clean commit whose code equals HEAD's. A
# folder that older code left there is not finished for this study: the run is trained
# again (its folder set aside first, `study_set_aside`) unless its committed record is
# current, and it is not collected.
study_out_run_is_current() {  # OUT RUN
  local summary="$1/$2/summary.json"
  [ -f "$summary" ] || return 1
  study_code_unchanged_since "$(study_record_commit "$summary")" "$(study_record_adjoint "$summary")"
}

# Moves a finished OUT/RUN that older code left to OUT/older/RUN-at-COMMIT (nothing is
# deleted), so that the run can be trained into its folder again.
study_set_aside() {  # OUT RUN
  local summary="$1/$2/summary.json" commit dest
  [ -f "$summary" ] || return 0
  study_out_run_is_current "$1" "$2" && return 0
  commit=$(study_record_commit "$summary")
  dest="$1/older/$2-at-${commit:-unknown}"
  mkdir -p "$1/older"
  rm -rf "$dest"
  mv "$1/$2" "$dest"
  echo "study: set aside $1/$2 (trained at ${commit:-an unknown commit}, whose code differs from HEAD's) as $dest" >&2
}

# Whether run RUN has a committed record under RECORDS that is current: made by a clean
# commit whose code (STUDY_CODE_PATHS, less the adjoint-only files for a run without
# adjoint) equals HEAD's, or vouched for by witnesses (RECORDS/witnesses.tsv, written by
# `odegrud study-witness`): a chain of `same` verdicts of runs of the same entry from its
# record's commit to HEAD's code, each witness applying to code equal to its record_commit
# (the record's commit, or a paired witness's baseline commit), as src/study/staleness.rs.
study_record_is_current() {  # RECORDS RUN
  [ -n "$1" ] || return 1
  local run=$2 summary commit adjoint witness
  summary=$(study_record_summary "$1" "$run")
  [ -f "$summary" ] || return 1
  commit=$(study_record_commit "$summary")
  adjoint=$(study_record_adjoint "$summary")
  study_code_unchanged_since "$commit" "$adjoint" && return 0
  # A run that stopped at the epoch cap took a path its entry's other runs did not: only a
  # witness of that run itself vouches for it.
  local own=""
  study_record_capped "$summary" && own=1
  local frontier=$commit seen=" " next at pair from to pairs
  pairs=$(study_witness_pairs "$1" "$run" same "$own")
  while [ -n "$frontier" ]; do
    next=""
    for at in $frontier; do
      [[ $seen == *" $at "* ]] && continue
      seen="$seen$at "
      for pair in $pairs; do
        from=${pair%%:*}; to=${pair##*:}
        study_code_equal "$from" "$at" "$adjoint" || continue
        study_code_unchanged_since "$to" "$adjoint" && return 0
        next="$next $to"
      done
    done
    frontier=$next
  done
  return 1
}

# Asked for every run of the list over the same few commits, and each answer is a `git
# diff`: remembered per shell, the list takes seconds, not minutes.
declare -gA STUDY_CODE_EQUAL_SEEN=()

# Whether COMMIT_A and COMMIT_B are clean, known commits with the same code and numeric
# crates (the adjoint-only files count only when ADJOINT is non-empty).
study_code_equal() {  # COMMIT_A COMMIT_B ADJOINT
  local key="$1 $2 ${3:-}" rc=0
  case ${STUDY_CODE_EQUAL_SEEN[$key]:-} in 0) return 0 ;; 1) return 1 ;; esac
  study_code_equal_uncached "$@" || rc=1
  STUDY_CODE_EQUAL_SEEN[$key]=$rc
  return $rc
}

study_code_equal_uncached() {  # COMMIT_A COMMIT_B ADJOINT
  [ "$1" = "$2" ] && return 0
  local c file
  for c in "$1" "$2"; do
    case $c in ""|unknown|*-dirty) return 1 ;; esac
    git cat-file -e "$c^{commit}" 2>/dev/null || return 1
  done
  # shellcheck disable=SC2086
  while read -r file; do
    [ -z "$file" ] && continue
    [ -z "$3" ] && study_is_adjoint_only "$file" && continue
    return 1
  done < <(git diff --name-only "$1" "$2" -- $STUDY_CODE_PATHS)
  [ "$(study_numeric_locks "$1")" = "$(study_numeric_locks "$2")" ]
}

# RECORD_COMMIT:WITNESS_COMMIT of every witness of RUN's entry with VERDICT; with OWN
# non-empty, of RUN itself only.
study_witness_pairs() {  # RECORDS RUN VERDICT [OWN]
  local file=$1/witnesses.tsv problem entry run only=""
  [ -f "$file" ] || return 0
  read -r problem entry run <<<"$(study_run_parts "$2")"
  [ -n "${4:-}" ] && only=$run
  awk -F'\t' -v p="$problem" -v e="$entry" -v v="$3" -v r="$only" 'NR > 1 && $1 == p && $2 == e && $6 == v && (r == "" || $3 == r) { print $4 ":" $5 }' "$file"
}

# The parts of a run name <problem>-<entry>-fold<k>-seed<s>: "PROBLEM ENTRY fold<k>-seed<s>".
study_run_parts() {  # RUN
  local rest=${1#*-}
  echo "${1%%-*} ${rest%-fold*} fold${rest##*-fold}"
}

# RECORDS/<problem>/<entry>/fold<k>-seed<s>/summary.json of run RUN.
study_record_summary() {  # RECORDS RUN
  local problem entry run
  read -r problem entry run <<<"$(study_run_parts "$2")"
  echo "$1/$problem/$entry/$run/summary.json"
}

# The git commit a summary.json records.
study_record_commit() {  # SUMMARY
  grep -o '"git_commit": *"[^"]*"' "$1" | head -n 1 | sed 's/.*: *"\(.*\)"/\1/'
}

# "1" when the run may have used the adjoint (its resolved config says so, or is missing:
# then every file counts), else "".
study_record_adjoint() {  # SUMMARY
  local config=${1%/summary.json}/config.yaml
  [ -f "$config" ] && ! grep -Eq '^ *adjoint: *true' "$config" && return 0
  echo 1
}

# Whether COMMIT's code and numeric crates equal HEAD's (study_code_equal against HEAD's
# sha, so a commit made while the study runs is asked about afresh).
study_code_unchanged_since() {  # COMMIT ADJOINT
  study_code_equal "$1" "$(git rev-parse -q --verify HEAD 2>/dev/null)" "${2:-}"
}

# The witness commits of RUN's entry whose verdict on a record made at COMMIT was VERDICT;
# with OWN non-empty, of RUN itself only.
study_witness_commits() {  # RECORDS RUN COMMIT VERDICT [OWN]
  local file=$1/witnesses.tsv problem entry run only=""
  [ -f "$file" ] || return 0
  read -r problem entry run <<<"$(study_run_parts "$2")"
  [ -n "${5:-}" ] && only=$run
  awk -F'\t' -v p="$problem" -v e="$entry" -v c="$3" -v v="$4" -v r="$only" 'NR > 1 && $1 == p && $2 == e && $4 == c && $6 == v && (r == "" || $3 == r) { print $5 }' "$file"
}

# Whether the record SUMMARY stopped at its epoch cap (epochs_run >= its config's training.epochs).
study_record_capped() {  # SUMMARY
  local config=${1%/summary.json}/config.yaml ran cap
  [ -f "$config" ] || return 1
  ran=$(grep -o '"epochs_run": *[0-9]*' "$1" | head -n 1 | grep -o '[0-9]*$')
  cap=$(awk '/^training:/ { t = 1; next } /^[^ #]/ { t = 0 } t && $1 == "epochs:" { print $2; exit }' "$config")
  [ -n "$ran" ] && [ -n "$cap" ] && [ "$ran" -ge "$cap" ]
}

# The witness runs to train: of the pending lines whose run has a committed (stale) record,
# the first of each (problem, entry, record commit) and every run that stopped at the
# epoch cap, unless a witness at HEAD's code already found that entry changed (then all
# its runs are trained again instead).
study_witness_runs() {  # RECORDS PENDING_LINES
  local line run summary commit adjoint key seen=" " w changed
  [ -n "$2" ] || return 0
  while read -r line; do
    run=${line%% *}
    summary=$(study_record_summary "$1" "$run")
    [ -f "$summary" ] || continue
    commit=$(study_record_commit "$summary")
    adjoint=$(study_record_adjoint "$summary")
    key="${run%-fold*}@$commit"
    study_record_capped "$summary" && key="$run@$commit"
    [[ $seen == *" $key "* ]] && continue
    seen="$seen$key "
    changed=""
    for w in $(study_witness_commits "$1" "$run" "$commit" differs); do
      study_code_unchanged_since "$w" "$adjoint" && changed=1
    done
    [ -z "$changed" ] && echo "$line"
  done <<<"$2"
}

# The train command of one run line, continuing it when it has a checkpoint.
study_train_command() {  # ODEGRUD OUT LINE...
  local bin=$1 out=$2 run=$3 cfg=$4 fold=$5 seed=$6; shift 6
  local args=("$bin" train --config "$cfg" --fold "$fold" --seed "$seed" --out "$out" --set "output.run_name=$run")
  local kv
  for kv in "$@"; do args+=(--set "$kv"); done
  [ -d "$out/$run/last" ] && args+=(--resume)
  printf '%q ' "${args[@]}"
}

# Writes each (config, resolution) cache the given run lines need, one after another, so
# that parallel runs only read it.
# A config of the trees or the stack prepares through its problem's grud.yaml, whose data
# section is the same (tests/study.rs checks it): one cache per (data section, resolution).
study_prepare_caches() {  # ODEGRUD OUT LINES
  [ -n "$3" ] || return 0
  echo "$3" | awk '{res="60"; for (i=5;i<=NF;i++) if ($i ~ /^data.resolution_minutes=/) {split($i,a,"="); res=a[2]}; print $2, res}' |
    while read -r cfg res; do
      grep -Eq '^  kind: (gbdt|stack)$' "$cfg" && cfg="$(dirname "$cfg")/grud.yaml"
      echo "$cfg $res"
    done | sort -u |
    while read -r cfg res; do
      local card_sets=()
      [ -n "$STUDY_CARD" ] && card_sets=(--set "data.card=$STUDY_CARD" --set data.problem=card --set "data.cache=$STUDY_CARD_CACHES/card-${res}min.h5")
      "$1" train --prepare-only --config "$cfg" --set "output.dir=$2" --set "data.resolution_minutes=$res" "${card_sets[@]}"
    done
}
