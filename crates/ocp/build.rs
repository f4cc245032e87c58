//! Links IPOPT through `pkg-config` and tells the binding which C `Bool` the installed header uses:
//! IPOPT 3.11–3.13 declare `typedef int Bool`, 3.14 and later use C99 `bool`.

use std::process::Command;

fn pkg_config(args: &[&str]) -> Result<String, String> {
    let out = Command::new("pkg-config")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run pkg-config: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "`pkg-config {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    println!("cargo:rustc-check-cfg=cfg(ipopt_c99_bool)");
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    let version = pkg_config(&["--modversion", "ipopt"]).unwrap_or_else(|e| {
        panic!("IPOPT not found ({e}); install coinor-libipopt-dev and pkg-config")
    });
    let mut parts = version.split('.').map(|s| s.parse::<u32>().unwrap_or(0));
    let (major, minor) = (parts.next().unwrap_or(0), parts.next().unwrap_or(0));
    if (major, minor) >= (3, 14) {
        println!("cargo:rustc-cfg=ipopt_c99_bool");
    }
    let libs = pkg_config(&["--libs", "ipopt"]).unwrap_or_else(|e| panic!("{e}"));
    let mut dirs: Vec<String> = Vec::new();
    let mut names: Vec<String> = Vec::new();
    for flag in libs.split_whitespace() {
        if let Some(dir) = flag.strip_prefix("-L") {
            println!("cargo:rustc-link-search=native={dir}");
            dirs.push(dir.to_string());
        } else if let Some(lib) = flag.strip_prefix("-l") {
            names.push(lib.to_string());
        }
    }
    // Debian's ipopt.pc lists the static-link dependencies too (lapack, blas, …), whose
    // unversioned `.so` may be absent; the shared libipopt records them itself (DT_NEEDED), so
    // only libraries that can be found are passed on.
    let standard = [
        "/usr/lib",
        "/usr/lib/x86_64-linux-gnu",
        "/lib/x86_64-linux-gnu",
        "/usr/local/lib",
        "/usr/lib64",
    ];
    let findable = |name: &str| {
        dirs.iter().map(String::as_str).chain(standard).any(|d| {
            let base = std::path::Path::new(d);
            base.join(format!("lib{name}.so")).exists()
                || base.join(format!("lib{name}.a")).exists()
        })
    };
    for name in names {
        if name == "ipopt" || findable(&name) {
            println!("cargo:rustc-link-lib={name}");
        }
    }
}
