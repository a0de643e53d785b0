#!/usr/bin/env bash
# Fly what remains of the decisive comparison, in the protocol's order, each step resumable:
#   1. the held-out table (seed 34000, 400 flights, every frozen rule, blind);
#   2. the contact-robustness flights (runs 0-149 under `bouncy`, then `mujoco-default`: the
#      primary family's rules, the grid at F*'s close time only, blind);
#   3. PPO_seed's state-blind controls from its held-out close times (controls.toml), flown
#      on the 400 held-out flights for themselves alone (blind).
# Each step skips what its stores already hold, so rerunning after an interruption (a session's
# end, Ctrl-C) goes on where it stopped. Nothing here prints an outcome; the report is the
# separate last step (README.md). Commit each block's .xz as it completes (the runner rewrites it
# then, and every 30 min while a block is being flown).
# Edit it by writing a new file and renaming it over this one (a running bash reads the file
# as it goes; an edit in place would change what it reads next).
# Usage: nohup nice -n 5 bash docs/results/decisive/run_remaining.sh > /tmp/decisive.log 2>&1 &
set -euo pipefail
cd "$(dirname "$0")/../../.."
python="${PYTHON:-.venv/bin/python}"
here=docs/results/decisive
# F*'s close time, the contact flights' one grid time (their F* records reuse its captures)
f_star_s="$("$python" -c "import tomllib; r = tomllib.load(open('$here/primary_rules.toml', 'rb'))['rules']; print(next(x for x in r if x['key'] == 'F_star')['parameters']['close_time_s'])")"

"$python" -m studies.flight_blocks "$here/held-out" --seed 34000 --n 400 --block-size 25 \
    --workers 2 --rules "$here/rules.toml" --blind
for contact in bouncy mujoco-default; do
    mkdir -p "$here/contact-$contact"  # the runner flies into an existing folder only
    "$python" -m studies.flight_blocks "$here/contact-$contact" --seed 34000 --n 150 \
        --block-size 25 --workers 2 --config "$here/contact-$contact.toml" \
        --grid-start-s "$f_star_s" --grid-stop-s "$f_star_s" \
        --rules "$here/primary_rules.toml" --blind
done
if [[ ! -f "$here/controls.toml" ]]; then
    "$python" -m studies.decisive controls "$here/frozen.json" --held-out "$here/held-out"
fi
"$python" -m studies.flight_blocks "$here/held-out" --seed 34000 --n 400 --block-size 25 \
    --workers 2 --rules "$here/controls.toml" --blind
echo "every flight of the decisive comparison is stored; the report is next (README.md)"
