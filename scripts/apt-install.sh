# Sourced by the project's scripts: `apt_install PACKAGE...` installs Debian packages the way every script here
# does it (as root, non-interactive, quietly), or says why it cannot.
apt_install() {
    echo "installing Debian packages: $*"
    if [[ $(id -u) -ne 0 ]]; then
        echo "error: installing them needs root (apt-get); install $* and re-run" >&2
        exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "$@" >/dev/null
}
