#!/usr/bin/env bash
# Make the credentials compose.yaml uses, with fresh random passwords, in DIR (default
# deploy/secrets): user:password files for each router and one password file per login.
# Files are mode 0600; DIR is not committed (.gitignore).
set -euo pipefail
dir="${1:-$(dirname "$0")/secrets}"
mkdir -p "$dir"
umask 077
pw() { head -c 18 /dev/urandom | base64 | tr -d '/+=' ; }
site_b="$(pw)"; r30="$(pw)"; r31="$(pw)"
# Robots that attach to site A directly (none in this example, but the file may not be empty).
printf 'robot-1000:%s\n' "$(pw)" > "$dir/robots-a.txt"
printf 'site-b:%s\n' "$site_b" > "$dir/sites.txt"
printf 'robot-30:%s\nrobot-31:%s\n' "$r30" "$r31" > "$dir/robots-b.txt"
printf '%s\n' "$site_b" > "$dir/site-b.password"
printf '%s\n' "$r30" > "$dir/robot-30.password"
printf '%s\n' "$r31" > "$dir/robot-31.password"
echo "credentials in $dir"
