#!/usr/bin/env bash
# Builds a small static FFmpeg into .ffmpeg/<version> (and points
# .ffmpeg/current at it) for the `proxypose` binary and the Python extension.
#
# Why: Debian's shared FFmpeg links some 130 shared libraries (every codec
# Debian enables), and resolving them dominates the start-up of a short
# `proxypose track`. This build has only the demuxers, decoders, encoders and
# muxers the tools use, linked into the binary; only libx264, libvpx and
# libdav1d stay shared.
#
# It is the version of the installed libavcodec-dev, from Debian's own
# source package (the upstream tarball and Debian's patches, checked against
# the signed Release file of the archive), so the headers bindgen reads, the
# ABI and the decoders' output are those of the system FFmpeg.
#
# .cargo/config.toml points PKG_CONFIG_PATH at .ffmpeg/current/lib/pkgconfig;
# without .ffmpeg, pkg-config finds Debian's shared libraries as before.
# Idempotent: does nothing when the build for this version and these options
# is there. FFMPEG_JOBS sets make's -j (2).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
start=$(date +%s)

SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
need_apt=()
for pkg in libavcodec-dev nasm pkg-config libx264-dev libvpx-dev libdav1d-dev zlib1g-dev \
           curl xz-utils gpgv debian-archive-keyring make gcc; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "build-ffmpeg: installing ${need_apt[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
fi

# 7:5.1.9-0+deb12u1 -> 5.1.9
deb_version="$(dpkg-query -W -f='${Version}' libavcodec-dev)"
version="${deb_version#*:}"
version="${version%-*}"

# Every option changes the build's stamp, so editing this list rebuilds.
config=(
  --enable-static --disable-shared
  # The Python extension is a shared object and test binaries are PIE.
  --enable-pic
  # Debug info would only make the archives, and every binary linked with them, bigger.
  --disable-debug
  --disable-programs --disable-doc --disable-network
  --disable-avdevice --disable-avfilter --disable-postproc --disable-swresample
  # Only what is named here is linked, whatever else the machine has.
  --disable-autodetect --enable-pthreads --enable-zlib
  --enable-gpl --enable-libx264 --enable-libvpx --enable-libdav1d
  --disable-everything
  # What users and the tests read. Audio is demuxed (and skipped), never decoded.
  --enable-decoder=h264,hevc,vp8,vp9,libdav1d,av1,mpeg4,h263,mpeg2video,mpeg1video
  --enable-decoder=mjpeg,png,apng,gif,rawvideo,prores,ffv1,theora,vp3,huffyuv,ffvhuff,utvideo
  --enable-demuxer=mov,matroska,avi,gif,yuv4mpegpipe,mpegts,mpegps,mpegvideo,flv,ogg,wav
  --enable-demuxer=image2,image_png_pipe,image_jpeg_pipe,apng,mjpeg,h264,hevc,m4v,ivf,obu,av1
  --enable-parser=h264,hevc,vp8,vp9,av1,mpeg4video,mpegvideo,mjpeg,png,gif,vp3
  --enable-parser=aac,ac3,mpegaudio,opus,vorbis,flac
  # What the writer makes (generator-native/src/video/writer.rs).
  --enable-encoder=libx264,libvpx_vp9
  --enable-muxer=mp4,mov,webm,matroska
  --enable-bsf=vp9_superframe,vp9_superframe_split,h264_mp4toannexb,hevc_mp4toannexb
  --enable-bsf=extract_extradata,aac_adtstoasc,av1_frame_split
  --enable-protocol=file,pipe
)
stamp="$deb_version $(printf '%s\n' "${config[@]}" | sha256sum | cut -c1-16)"

root="$repo/.ffmpeg"
prefix="$root/$version"
if [ -f "$prefix/lib/libavcodec.a" ] && [ "$(cat "$prefix/.stamp" 2>/dev/null)" = "$stamp" ]; then
  ln -sfn "$version" "$root/current"
  echo "build-ffmpeg: FFmpeg $version is built in $prefix" >&2
  exit 0
fi

# The source package of the installed version: bookworm (point releases) or
# bookworm-security. InRelease is checked with the archive keyring, Sources.xz
# against InRelease, the tarballs against Sources.
codename="$(. /etc/os-release && echo "$VERSION_CODENAME")"
src="$root/src"
mkdir -p "$src"
found=""
for archive in "http://deb.debian.org/debian $codename" \
               "http://deb.debian.org/debian-security $codename-security"; do
  base="${archive% *}"; suite="${archive#* }"
  dl="$src/$suite"
  mkdir -p "$dl"
  curl -fsSL -o "$dl/InRelease" "$base/dists/$suite/InRelease"
  rm -f "$dl/Release"
  gpgv --keyring /usr/share/keyrings/debian-archive-keyring.gpg \
    --output "$dl/Release" "$dl/InRelease" 2>"$dl/gpgv.log" ||
    { cat "$dl/gpgv.log" >&2; echo "build-ffmpeg: $base/dists/$suite/InRelease: bad signature" >&2; exit 1; }
  want="$(awk '/^SHA256:/{s=1;next} /^[^ ]/{s=0} s && $3=="main/source/Sources.xz"{print $1}' "$dl/Release")"
  curl -fsSL -o "$dl/Sources.xz" "$base/dists/$suite/main/source/Sources.xz"
  echo "$want  $dl/Sources.xz" | sha256sum -c --quiet -
  # awk reads to the end: exiting early would fail the pipe (pipefail).
  stanza="$(xz -dc "$dl/Sources.xz" | awk -v v="$deb_version" '
    /^Package: /{pkg=$2} /^Version: /{ver=$2}
    /^$/{ if (pkg=="ffmpeg" && ver==v && !done) { printf "%s", buf; done=1 } buf=""; pkg=""; ver=""; next }
    { buf = buf $0 "\n" }')"
  if [ -n "$stanza" ]; then found="$base"; break; fi
done
[ -n "$found" ] || { echo "build-ffmpeg: no source package ffmpeg $deb_version in Debian's archive" >&2; exit 1; }
dir="$(printf '%s' "$stanza" | awk '/^Directory: /{print $2}')"
sums="$(printf '%s' "$stanza" | awk '/^Checksums-Sha256:/{s=1;next} /^[^ ]/{s=0} s{print $1, $3}')"
orig="ffmpeg_${version}.orig.tar.xz"
debian="ffmpeg_${deb_version#*:}.debian.tar.xz"
for f in "$orig" "$debian"; do
  sum="$(echo "$sums" | awk -v f="$f" '$2==f{print $1}')"
  [ -n "$sum" ] || { echo "build-ffmpeg: $f is not in the source package" >&2; exit 1; }
  if ! echo "$sum  $src/$f" | sha256sum -c --status - 2>/dev/null; then
    curl -fsSL -o "$src/$f" "$found/$dir/$f"
    echo "$sum  $src/$f" | sha256sum -c --quiet -
  fi
done

build="$root/build-$version"
rm -rf "$build" "$prefix"
mkdir -p "$build"
tar -xJf "$src/$orig" -C "$build" --strip-components=1
tar -xJf "$src/$debian" -C "$build"
# Debian's patches, as its packages are built.
if [ -f "$build/debian/patches/series" ]; then
  for p in $(awk '!/^[[:space:]]*(#|$)/{print $1}' "$build/debian/patches/series"); do
    patch -d "$build" -p1 -s <"$build/debian/patches/$p"
  done
fi
cd "$build"
echo "build-ffmpeg: configuring FFmpeg $version" >&2
./configure --prefix="$prefix" "${config[@]}" >configure.log 2>&1 ||
  { tail -30 configure.log ffbuild/config.log >&2; exit 1; }
make -j"${FFMPEG_JOBS:-2}" >make.log 2>&1 || { tail -40 make.log >&2; exit 1; }
make install >>make.log 2>&1

# ffmpeg-sys-next asks pkg-config without --static: each library's Libs must
# name what it needs (Requires.private, Libs.private), or a link against the
# archives misses their dependencies.
for pc in "$prefix"/lib/pkgconfig/*.pc; do
  priv_libs="$(sed -n 's/^Libs\.private: *//p' "$pc")"
  priv_req="$(sed -n 's/^Requires\.private: *//p' "$pc")"
  sed -i -e "s|^Libs: \(.*\)|Libs: \1 $priv_libs|" -e '/^Libs\.private:/d' \
         -e "s|^Requires: *\(.*\)|Requires: \1${priv_req:+, $priv_req}|" -e '/^Requires\.private:/d' \
         -e 's|^Requires: , |Requires: |' "$pc"
done
echo "$stamp" >"$prefix/.stamp"
ln -sfn "$version" "$root/current"
cd "$repo"
rm -rf "$build"

# ffmpeg-sys-next's build script reruns only when PKG_CONFIG_PATH changes, and
# it does not: its cached link lines would still name the system libraries.
if command -v cargo >/dev/null 2>&1; then
  # `clean -p` without --release cleans the dev profile only.
  cargo clean -q -p ffmpeg-sys-next 2>/dev/null || true
  cargo clean -q -p ffmpeg-sys-next --release 2>/dev/null || true
fi
echo "build-ffmpeg: FFmpeg $version built into $prefix in $(( $(date +%s) - start )) s" >&2
