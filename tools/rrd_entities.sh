# Sourced by the live rerun checks. same_entities CLI RECEIVED.rrd EXPORT.rrd LABEL: the
# recording's entities (the entity list of `rerun rrd stats`, the blueprint's own entities —
# views and containers, named by random ids — left out) of a received stream, after the CLI's
# own `rrd merge` and `rrd verify`, against those of `kokone export rerun`; a difference is
# printed and fails. Writes RECEIVED.txt and EXPORT.txt beside the files.
rrd_entities() { "$1" rrd stats "$2" 2>/dev/null | awk '/^Num chunks per entity/ {on=1; getline; next} on && NF==0 {exit} on {sub(/:.*/, ""); print}' | sort; }
same_entities() {
  local cli=$1 received=$2 export=$3 label=$4
  local layout='^/(container|view|viewport|time_panel|blueprint_panel|selection_panel|top_panel)(/|$)'
  "$cli" rrd merge "$received" -o "${received%.rrd}-merged.rrd" 2> /dev/null
  "$cli" rrd verify "${received%.rrd}-merged.rrd"
  rrd_entities "$cli" "${received%.rrd}-merged.rrd" | grep -Ev "$layout" > "${received%.rrd}.txt" || true
  rrd_entities "$cli" "$export" | grep -Ev "$layout" > "${export%.rrd}.txt" || true
  if ! diff -u "${export%.rrd}.txt" "${received%.rrd}.txt"; then
    echo "$label: the received entities differ from the file export's" >&2
    return 1
  fi
}
