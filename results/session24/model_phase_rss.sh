#!/usr/bin/env bash
# Peak RSS (kB, sampled every 0.5 s) of one more iteration's model phase of a finished run: RUN is resumed for one
# iteration beyond its last and stopped when policy optimisation starts. Session 24 ran it on two copies of
# runs/s24-contact-s2-50, with PYTHONPATH set to a checkout of the tree before the fit stopped copying its data and
# unset (the installed tree, after).    usage: results/session24/model_phase_rss.sh RUN_COPY ITERATIONS
set -u
run=$1
modbot train --resume "$run" --set iterations="$2" > "$run.log" 2>&1 &
pid=$!; peak=0; in_model=0
while kill -0 $pid 2>/dev/null; do
  rss=$(ps -o rss= -p $pid); [ -n "$rss" ] && [ "$rss" -gt $peak ] && peak=$rss
  phase=$(python3 -c "import json; print(json.load(open('$run/progress.json'))['phase'])" 2>/dev/null)
  [ "$phase" = model ] && in_model=1
  if [ $in_model = 1 ] && [ "$phase" = policy ]; then kill $pid; break; fi
  sleep 0.5
done
echo "$run peak_rss_kB $peak"
