//! Finding V4L2 capture devices: `/dev/v4l/by-id/*` and `/dev/video*`, each node once.

use super::device::{Capabilities, Device, Offer, Opener, RealOpener, offers, open_hint};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One capture device.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Listed {
    /// The device node (`/dev/video0`).
    pub node: PathBuf,
    /// Stable names of the node (`/dev/v4l/by-id/…`): use one of these in the config.
    pub by_id: Vec<PathBuf>,
    /// What the driver reports.
    pub caps: Capabilities,
    /// Its formats, sizes and rates.
    pub formats: Vec<Offer>,
}

/// A node that could not be looked at.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Unreadable {
    /// The device node.
    pub node: PathBuf,
    /// Why, and what to check.
    pub reason: String,
}

/// What a scan found.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Listing {
    /// Capture devices.
    pub devices: Vec<Listed>,
    /// Nodes that could not be opened or queried.
    pub unreadable: Vec<Unreadable>,
}

/// The video nodes under `/dev`, canonical path first with its by-id aliases.
pub fn candidate_nodes(dev: &Path) -> Vec<(PathBuf, Vec<PathBuf>)> {
    let mut nodes: BTreeMap<PathBuf, Vec<PathBuf>> = BTreeMap::new();
    if let Ok(rd) = std::fs::read_dir(dev.join("v4l/by-id")) {
        for e in rd.flatten() {
            let p = e.path();
            if let Ok(real) = std::fs::canonicalize(&p) {
                nodes.entry(real).or_default().push(p);
            }
        }
    }
    if let Ok(rd) = std::fs::read_dir(dev) {
        for e in rd.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if let Some(n) = name.strip_prefix("video")
                && !n.is_empty()
                && n.bytes().all(|b| b.is_ascii_digit())
            {
                let p = e.path();
                let real = std::fs::canonicalize(&p).unwrap_or(p);
                nodes.entry(real).or_default();
            }
        }
    }
    let mut v: Vec<(PathBuf, Vec<PathBuf>)> = nodes
        .into_iter()
        .map(|(k, mut a)| {
            a.sort();
            (k, a)
        })
        .collect();
    // /dev/video2 before /dev/video10.
    v.sort_by_key(|(p, _)| {
        let s = p.to_string_lossy().to_string();
        let stem = s.trim_end_matches(|c: char| c.is_ascii_digit()).to_string();
        let n = s[stem.len()..].parse::<u64>().unwrap_or(u64::MAX);
        (stem, n)
    });
    v
}

/// Looks at each node through `opener`: capture devices with what they offer; metadata-only
/// and other non-capture nodes are left out.
pub fn list_with(opener: &mut dyn Opener, nodes: &[(PathBuf, Vec<PathBuf>)]) -> Listing {
    let mut out = Listing::default();
    for (node, by_id) in nodes {
        let mut dev: Box<dyn Device> = match opener.open(node) {
            Ok(d) => d,
            Err(e) => {
                out.unreadable.push(Unreadable {
                    node: node.clone(),
                    reason: open_hint(node, e.errno),
                });
                continue;
            }
        };
        let caps = match dev.capabilities() {
            Ok(c) => c,
            // Not a V4L2 node at all.
            Err(e) if e.errno == libc::ENOTTY || e.errno == libc::EINVAL => continue,
            Err(e) => {
                out.unreadable.push(Unreadable {
                    node: node.clone(),
                    reason: e.to_string(),
                });
                continue;
            }
        };
        if !caps.is_video_capture() {
            continue;
        }
        match offers(dev.as_mut()) {
            Ok(formats) => out.devices.push(Listed {
                node: node.clone(),
                by_id: by_id.clone(),
                caps,
                formats,
            }),
            Err(e) => out.unreadable.push(Unreadable {
                node: node.clone(),
                reason: e.to_string(),
            }),
        }
    }
    out
}

/// Scans `/dev` for V4L2 capture devices.
pub fn list_devices() -> Listing {
    let nodes = candidate_nodes(Path::new("/dev"));
    list_with(&mut RealOpener, &nodes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodes_are_found_once_with_their_by_id_names() {
        let dev = std::env::temp_dir().join(format!("unibidex-v4l2-list-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dev);
        std::fs::create_dir_all(dev.join("v4l/by-id")).expect("dir");
        for n in ["video0", "video1", "video10", "video2", "videoX", "vhci"] {
            std::fs::write(dev.join(n), b"").expect("node");
        }
        let id = dev.join("v4l/by-id/usb-Cam-video-index0");
        std::os::unix::fs::symlink("../../video0", &id).expect("symlink");
        let nodes = candidate_nodes(&dev);
        let real = |n: &str| std::fs::canonicalize(dev.join(n)).expect("canonical");
        let names: Vec<PathBuf> = nodes.iter().map(|(p, _)| p.clone()).collect();
        assert_eq!(
            names,
            vec![
                real("video0"),
                real("video1"),
                real("video2"),
                real("video10")
            ]
        );
        assert_eq!(nodes[0].1, vec![id]);
        assert!(nodes[1].1.is_empty());
        let _ = std::fs::remove_dir_all(&dev);
    }
}
