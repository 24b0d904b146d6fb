//! DDS Security configured the ROS 2 way (SROS2 keystore layout).
//!
//! * `ROS_SECURITY_ENABLE=true` turns security on (unset, empty or `false`:
//!   off; any other value is refused, so a typo cannot silently leave the
//!   node open).
//! * `ROS_SECURITY_STRATEGY=Enforce|Permissive` (unset or empty:
//!   Permissive, as in rcl; other values are refused). Enforce: the node
//!   refuses to start unless every file of its enclave is present and valid.
//!   Permissive: a missing keystore, enclave directory or file makes the node
//!   run without security (with a warning), as rcl + rmw_fastrtps do; files
//!   that are present but invalid are refused in both modes.
//! * `ROS_SECURITY_KEYSTORE=<dir>`: the keystore; the enclave's files are in
//!   `<dir>/enclaves/<enclave>/`.
//! * The enclave is `--ros-args --enclave /name` (or `-e`), overridden by
//!   `ROS_SECURITY_ENCLAVE_OVERRIDE` as in rcl; default `/`.
//!
//! The pure part (variables → [`Security`], enclave names, file presence and
//! PEM/S-MIME shapes) is always built; the cryptographic checks (chains,
//! signatures, key/cert match, subject granted) and the rustdds plugins need
//! the cargo feature `security`.

use std::path::{Path, PathBuf};

/// The files of an enclave, SROS2 names, with what each one is.
pub const ENCLAVE_FILES: [(&str, &str); 6] = [
    ("identity_ca.cert.pem", "identity CA certificate"),
    ("cert.pem", "identity certificate"),
    ("key.pem", "private key"),
    ("permissions_ca.cert.pem", "permissions CA certificate"),
    ("governance.p7s", "signed governance document"),
    ("permissions.p7s", "signed permissions document"),
];

/// `ROS_SECURITY_STRATEGY`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    Enforce,
    Permissive,
}

/// What the environment and the command line ask for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Security {
    Off,
    On {
        strategy: Strategy,
        /// `ROS_SECURITY_KEYSTORE`; `None` when unset or empty.
        keystore: Option<PathBuf>,
        /// Absolute enclave name, e.g. `/adaptive_sph`.
        enclave: String,
    },
}

/// True when this binary was built with the `security` feature.
pub const BUILT_WITH_SECURITY: bool = cfg!(feature = "security");

/// An enclave name is `/` or absolute segments of `[A-Za-z0-9_]` (rcl
/// validates it like a namespace).
pub fn validate_enclave(name: &str) -> Result<(), String> {
    if name == "/" {
        return Ok(());
    }
    if !name.starts_with('/') {
        return Err(format!(
            "enclave `{name}` must be absolute (start with `/`)"
        ));
    }
    for seg in name[1..].split('/') {
        if seg.is_empty() {
            return Err(format!(
                "enclave `{name}` has an empty segment (`//` or a trailing `/`)"
            ));
        }
        if !seg.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!(
                "enclave `{name}`: segment `{seg}` may hold only letters, digits and `_`"
            ));
        }
        if seg.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(format!(
                "enclave `{name}`: segment `{seg}` must not start with a digit"
            ));
        }
    }
    Ok(())
}

/// From the values of the ROS security variables and `--enclave`.
pub fn from_vars(
    enable: Option<&str>,
    strategy: Option<&str>,
    keystore: Option<&str>,
    enclave_override: Option<&str>,
    cli_enclave: Option<&str>,
) -> Result<Security, String> {
    match enable.map(str::trim).unwrap_or("") {
        "" | "false" => return Ok(Security::Off),
        "true" => {}
        other => {
            return Err(format!(
                "ROS_SECURITY_ENABLE must be `true` or `false`, got `{other}`"
            ))
        }
    }
    let strategy = match strategy.map(str::trim).unwrap_or("") {
        "Enforce" => Strategy::Enforce,
        "" | "Permissive" => Strategy::Permissive,
        other => {
            return Err(format!(
                "ROS_SECURITY_STRATEGY must be `Enforce` or `Permissive`, got `{other}`"
            ))
        }
    };
    let keystore = keystore
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(PathBuf::from);
    let enclave = match enclave_override.map(str::trim).filter(|s| !s.is_empty()) {
        Some(e) => {
            validate_enclave(e).map_err(|m| format!("ROS_SECURITY_ENCLAVE_OVERRIDE: {m}"))?;
            e.to_string()
        }
        None => match cli_enclave {
            Some(e) => {
                validate_enclave(e).map_err(|m| format!("--enclave: {m}"))?;
                e.to_string()
            }
            None => "/".to_string(),
        },
    };
    Ok(Security::On {
        strategy,
        keystore,
        enclave,
    })
}

/// From the process environment and `--enclave`.
pub fn from_env(cli_enclave: Option<&str>) -> Result<Security, String> {
    let env = |k: &str| std::env::var(k).ok();
    from_vars(
        env("ROS_SECURITY_ENABLE").as_deref(),
        env("ROS_SECURITY_STRATEGY").as_deref(),
        env("ROS_SECURITY_KEYSTORE").as_deref(),
        env("ROS_SECURITY_ENCLAVE_OVERRIDE").as_deref(),
        cli_enclave,
    )
}

/// `<keystore>/enclaves/<enclave>` (the enclave `/` is `enclaves/` itself).
pub fn enclave_dir(keystore: &Path, enclave: &str) -> PathBuf {
    let mut d = keystore.join("enclaves");
    for seg in enclave.split('/').filter(|s| !s.is_empty()) {
        d.push(seg);
    }
    d
}

/// What the node will do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Plan {
    /// No security; with the reason when security was asked for (Permissive).
    Plain { warning: Option<String> },
    /// Security with the enclave files in `dir` (checked).
    Secure { dir: PathBuf, enclave: String },
}

/// Decides, from `sec`, whether and with which files the participant is
/// secured, and checks the files. An `Err` names the file and the reason.
pub fn plan(sec: &Security) -> Result<Plan, String> {
    let (strategy, keystore, enclave) = match sec {
        Security::Off => return Ok(Plan::Plain { warning: None }),
        Security::On {
            strategy,
            keystore,
            enclave,
        } => (*strategy, keystore, enclave),
    };
    let missing = |what: String| -> Result<Plan, String> {
        match strategy {
            Strategy::Enforce => Err(format!("security (Enforce): {what}")),
            Strategy::Permissive => Ok(Plan::Plain {
                warning: Some(format!(
                    "security (Permissive): {what}; running WITHOUT security"
                )),
            }),
        }
    };
    let Some(keystore) = keystore else {
        return missing("ROS_SECURITY_KEYSTORE is not set".into());
    };
    let dir = enclave_dir(keystore, enclave);
    if !dir.is_dir() {
        return missing(format!(
            "no directory {} for enclave `{enclave}` in keystore {}",
            dir.display(),
            keystore.display()
        ));
    }
    let absent: Vec<String> = ENCLAVE_FILES
        .iter()
        .filter(|(f, _)| !dir.join(f).is_file())
        .map(|(f, what)| format!("{} ({what})", dir.join(f).display()))
        .collect();
    if !absent.is_empty() {
        return missing(format!("missing {}", absent.join(", ")));
    }
    if !BUILT_WITH_SECURITY {
        return Err(
            "ROS_SECURITY_ENABLE=true but this binary was built without DDS Security: \
             rebuild with `cargo build --release --features security`"
                .into(),
        );
    }
    check_files(&dir)?;
    Ok(Plan::Secure {
        dir,
        enclave: enclave.clone(),
    })
}

fn read(dir: &Path, name: &str) -> Result<Vec<u8>, String> {
    let p = dir.join(name);
    let b = std::fs::read(&p).map_err(|e| format!("{}: cannot read: {e}", p.display()))?;
    if b.iter().all(u8::is_ascii_whitespace) {
        return Err(format!("{}: empty file", p.display()));
    }
    Ok(b)
}

fn contains(hay: &[u8], needle: &str) -> bool {
    hay.windows(needle.len()).any(|w| w == needle.as_bytes())
}

/// Checks the shapes of the enclave files (PEM blocks, S/MIME), and with the
/// `security` feature their cryptography. Errors name the file and the reason.
pub fn check_files(dir: &Path) -> Result<(), String> {
    let path = |n: &str| dir.join(n).display().to_string();
    for cert in [
        "identity_ca.cert.pem",
        "cert.pem",
        "permissions_ca.cert.pem",
    ] {
        if !contains(&read(dir, cert)?, "-----BEGIN CERTIFICATE-----") {
            return Err(format!(
                "{}: not a PEM certificate (no `BEGIN CERTIFICATE` block)",
                path(cert)
            ));
        }
    }
    let key = read(dir, "key.pem")?;
    if contains(&key, "-----BEGIN ENCRYPTED PRIVATE KEY-----") {
        return Err(format!(
            "{}: the key is password-protected, which rustdds cannot use (SROS2 keys are not)",
            path("key.pem")
        ));
    }
    if contains(&key, "-----BEGIN EC PRIVATE KEY-----") {
        return Err(format!(
            "{}: an SEC1 `EC PRIVATE KEY`; rustdds needs PKCS#8 \
             (convert with `openssl pkcs8 -topk8 -nocrypt -in key.pem -out key8.pem`)",
            path("key.pem")
        ));
    }
    if !contains(&key, "-----BEGIN PRIVATE KEY-----") {
        return Err(format!(
            "{}: not a PEM PKCS#8 private key (no `BEGIN PRIVATE KEY` block)",
            path("key.pem")
        ));
    }
    for doc in ["governance.p7s", "permissions.p7s"] {
        let b = read(dir, doc)?;
        if !contains(&b, "multipart/signed") && !contains(&b, "application/pkcs7-mime") {
            return Err(format!(
                "{}: not an S/MIME signed document (sign the XML with `openssl smime -sign`)",
                path(doc)
            ));
        }
    }
    #[cfg(feature = "security")]
    crypto::check(dir)?;
    Ok(())
}

#[cfg(feature = "security")]
mod crypto {
    //! The cryptographic checks, with OpenSSL (the library rustdds' security
    //! also links).
    use std::path::Path;

    use openssl::asn1::Asn1Time;
    use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
    use openssl::pkey::PKey;
    use openssl::stack::Stack;
    use openssl::x509::store::X509StoreBuilder;
    use openssl::x509::{X509NameRef, X509};

    fn cert(dir: &Path, name: &str) -> Result<X509, String> {
        let p = dir.join(name);
        X509::from_pem(&super::read(dir, name)?)
            .map_err(|e| format!("{}: not a valid PEM certificate: {e}", p.display()))
    }

    fn in_validity(x: &X509, file: &str) -> Result<(), String> {
        let now = Asn1Time::days_from_now(0).map_err(|e| e.to_string())?;
        if x.not_before() > now {
            return Err(format!("{file}: not valid before {}", x.not_before()));
        }
        if x.not_after() < now {
            return Err(format!("{file}: expired on {}", x.not_after()));
        }
        Ok(())
    }

    /// `(short name, value)` pairs of an X.509 name, e.g. `[("CN", "/x")]`.
    pub fn name_pairs(n: &X509NameRef) -> Vec<(String, String)> {
        n.entries()
            .map(|e| {
                let k = e
                    .object()
                    .nid()
                    .short_name()
                    .map(str::to_string)
                    .unwrap_or_else(|_| e.object().to_string());
                let v = e.data().to_string().unwrap_or_default();
                (k, v)
            })
            .collect()
    }

    /// Verifies an S/MIME document against the permissions CA; returns the
    /// signed content (the XML, with its MIME header).
    fn verify_smime(dir: &Path, name: &str, ca: &X509) -> Result<Vec<u8>, String> {
        let p = dir.join(name).display().to_string();
        let bytes = super::read(dir, name)?;
        let (pkcs7, detached) =
            Pkcs7::from_smime(&bytes).map_err(|e| format!("{p}: not valid S/MIME: {e}"))?;
        let mut store = X509StoreBuilder::new().map_err(|e| e.to_string())?;
        store.add_cert(ca.clone()).map_err(|e| e.to_string())?;
        let store = store.build();
        let certs = Stack::new().map_err(|e| e.to_string())?;
        let mut out = Vec::new();
        pkcs7
            .verify(
                &certs,
                &store,
                detached.as_deref(),
                Some(&mut out),
                Pkcs7Flags::empty(),
            )
            .map_err(|e| {
                format!(
                    "{p}: signature does not verify against permissions_ca.cert.pem \
                     (tampered, or signed by another CA): {e}"
                )
            })?;
        Ok(out)
    }

    /// The `<subject_name>` values of a permissions document.
    pub fn subject_names(xml: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut rest = xml;
        while let Some(i) = rest.find("<subject_name>") {
            rest = &rest[i + "<subject_name>".len()..];
            if let Some(j) = rest.find("</subject_name>") {
                out.push(rest[..j].trim().to_string());
                rest = &rest[j..];
            } else {
                break;
            }
        }
        out
    }

    /// `CN=/a,O=b` as sorted `(key, value)` pairs (order-insensitive match).
    pub fn parse_dn(s: &str) -> Vec<(String, String)> {
        let mut v: Vec<(String, String)> = s
            .split(',')
            .filter_map(|kv| kv.split_once('='))
            .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
            .collect();
        v.sort();
        v
    }

    pub fn check(dir: &Path) -> Result<(), String> {
        let path = |n: &str| dir.join(n).display().to_string();
        let id_ca = cert(dir, "identity_ca.cert.pem")?;
        let perm_ca = cert(dir, "permissions_ca.cert.pem")?;
        let me = cert(dir, "cert.pem")?;
        in_validity(&id_ca, &path("identity_ca.cert.pem"))?;
        in_validity(&perm_ca, &path("permissions_ca.cert.pem"))?;
        in_validity(&me, &path("cert.pem"))?;
        let ca_key = id_ca.public_key().map_err(|e| e.to_string())?;
        if !me.verify(&ca_key).unwrap_or(false) {
            return Err(format!(
                "{}: not signed by identity_ca.cert.pem",
                path("cert.pem")
            ));
        }
        let key = PKey::private_key_from_pem(&super::read(dir, "key.pem")?)
            .map_err(|e| format!("{}: not a valid private key: {e}", path("key.pem")))?;
        let pubkey = me.public_key().map_err(|e| e.to_string())?;
        if !pubkey.public_eq(&key) {
            return Err(format!(
                "{}: does not belong to cert.pem (the public keys differ)",
                path("key.pem")
            ));
        }
        verify_smime(dir, "governance.p7s", &perm_ca)?;
        let perms = verify_smime(dir, "permissions.p7s", &perm_ca)?;
        let perms = String::from_utf8_lossy(&perms);
        let mut subject = name_pairs(me.subject_name());
        subject.sort();
        let grants = subject_names(&perms);
        if !grants.iter().any(|g| parse_dn(g) == subject) {
            let shown: Vec<String> = subject.iter().map(|(k, v)| format!("{k}={v}")).collect();
            return Err(format!(
                "{}: no grant for `{}`, the subject of cert.pem (grants: {})",
                path("permissions.p7s"),
                shown.join(","),
                if grants.is_empty() {
                    "none".to_string()
                } else {
                    grants.join("; ")
                }
            ));
        }
        Ok(())
    }
}

/// Adds the rustdds security plugins for the enclave in `dir` (checked by
/// [`plan`]) to `builder`.
#[cfg(feature = "security")]
pub fn secure_builder(
    builder: rustdds::DomainParticipantBuilder,
    dir: &Path,
) -> rustdds::DomainParticipantBuilder {
    // SROS2 keys carry no password.
    builder.builtin_security(
        rustdds::DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, String::new()),
    )
}

/// Applies `plan` to `builder`. Returns the builder and a one-line summary.
pub fn apply(
    builder: rustdds::DomainParticipantBuilder,
    plan: &Plan,
) -> Result<(rustdds::DomainParticipantBuilder, String), String> {
    match plan {
        Plan::Plain { .. } => Ok((builder, "off".to_string())),
        #[cfg(feature = "security")]
        Plan::Secure { dir, enclave } => Ok((
            secure_builder(builder, dir),
            format!("on (enclave {enclave}, {})", dir.display()),
        )),
        #[cfg(not(feature = "security"))]
        Plan::Secure { .. } => Err("built without the `security` feature".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variables() {
        assert_eq!(
            from_vars(None, None, None, None, None).unwrap(),
            Security::Off
        );
        assert_eq!(
            from_vars(Some("false"), Some("Enforce"), None, None, None).unwrap(),
            Security::Off
        );
        assert!(from_vars(Some("True"), None, None, None, None).is_err());
        assert!(from_vars(Some("true"), Some("enforce"), None, None, None).is_err());
        assert_eq!(
            from_vars(Some("true"), None, Some("/ks"), None, None).unwrap(),
            Security::On {
                strategy: Strategy::Permissive,
                keystore: Some("/ks".into()),
                enclave: "/".into()
            }
        );
        // the override wins over --enclave, as in rcl
        let s = from_vars(
            Some("true"),
            Some("Enforce"),
            Some("/ks"),
            Some("/b"),
            Some("/a"),
        )
        .unwrap();
        assert_eq!(
            s,
            Security::On {
                strategy: Strategy::Enforce,
                keystore: Some("/ks".into()),
                enclave: "/b".into()
            }
        );
        assert!(from_vars(Some("true"), None, None, None, Some("rel")).is_err());
        assert!(from_vars(Some("true"), None, None, Some("/a//b"), None).is_err());
    }

    #[test]
    fn enclave_names_and_dirs() {
        for ok in ["/", "/a", "/lab/adaptive_sph", "/a_1/b"] {
            assert!(validate_enclave(ok).is_ok(), "{ok}");
        }
        for bad in ["", "a", "/a/", "//", "/a-b", "/1a", "/a b"] {
            assert!(validate_enclave(bad).is_err(), "{bad}");
        }
        assert_eq!(
            enclave_dir(Path::new("/ks"), "/lab/node"),
            PathBuf::from("/ks/enclaves/lab/node")
        );
        assert_eq!(
            enclave_dir(Path::new("/ks"), "/"),
            PathBuf::from("/ks/enclaves")
        );
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("sph_sec_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn missing_files_enforce_refuses_permissive_runs_plain() {
        let ks = tmp("missing");
        let on = |strategy| Security::On {
            strategy,
            keystore: Some(ks.clone()),
            enclave: "/node".into(),
        };
        // no enclave directory
        let e = plan(&on(Strategy::Enforce)).unwrap_err();
        assert!(e.contains("enclaves/node") && e.contains("Enforce"), "{e}");
        match plan(&on(Strategy::Permissive)).unwrap() {
            Plan::Plain { warning: Some(w) } => assert!(w.contains("WITHOUT"), "{w}"),
            other => panic!("{other:?}"),
        }
        // a directory with some of the files: each missing one is named
        let dir = enclave_dir(&ks, "/node");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("cert.pem"), "x").unwrap();
        let e = plan(&on(Strategy::Enforce)).unwrap_err();
        for (f, _) in ENCLAVE_FILES.iter().filter(|(f, _)| *f != "cert.pem") {
            assert!(e.contains(f), "{f} not named in: {e}");
        }
        assert!(!e.contains("cert.pem (identity certificate)"), "{e}");
        // no keystore at all
        let e = plan(&Security::On {
            strategy: Strategy::Enforce,
            keystore: None,
            enclave: "/".into(),
        })
        .unwrap_err();
        assert!(e.contains("ROS_SECURITY_KEYSTORE"), "{e}");
        let _ = std::fs::remove_dir_all(&ks);
    }

    #[test]
    fn malformed_files_are_named_with_the_reason() {
        let dir = tmp("shapes");
        let cert = "-----BEGIN CERTIFICATE-----\nAAAA\n-----END CERTIFICATE-----\n";
        for (f, _) in ENCLAVE_FILES {
            std::fs::write(dir.join(f), cert).unwrap();
        }
        std::fs::write(dir.join("key.pem"), "-----BEGIN EC PRIVATE KEY-----\n").unwrap();
        let e = check_files(&dir).unwrap_err();
        assert!(e.contains("key.pem") && e.contains("PKCS#8"), "{e}");
        std::fs::write(dir.join("key.pem"), "-----BEGIN PRIVATE KEY-----\n").unwrap();
        let e = check_files(&dir).unwrap_err();
        assert!(e.contains("governance.p7s") && e.contains("S/MIME"), "{e}");
        std::fs::write(dir.join("cert.pem"), "   \n").unwrap();
        let e = check_files(&dir).unwrap_err();
        assert!(e.contains("cert.pem") && e.contains("empty"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[cfg(feature = "security")]
    #[test]
    fn subject_names_match_in_any_order() {
        let xml = "<grant name=\"a\"><subject_name> CN=/x,O=lab </subject_name></grant>\
                   <grant><subject_name>CN=/y</subject_name></grant>";
        let s = crypto::subject_names(xml);
        assert_eq!(s, vec!["CN=/x,O=lab".to_string(), "CN=/y".to_string()]);
        assert_eq!(
            crypto::parse_dn("O=lab, CN=/x"),
            crypto::parse_dn("CN=/x,O=lab")
        );
        assert_ne!(crypto::parse_dn("CN=/x"), crypto::parse_dn("CN=/y"));
    }
}
