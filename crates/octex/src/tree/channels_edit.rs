//! Removing and renaming channels (adding is [`Octex::add_channel`]).
//!
//! A channel is a column of the tree's structure-of-arrays storage, so removing one drops its
//! byte vectors and cuts its bytes out of every normal-tagged extra record; the tree's shape,
//! areas, normals and the other channels' samples are untouched, bit for bit.

use super::{ChannelDesc, Octex};
use crate::error::{Error, Result};

impl Octex {
    /// The index of the channel called `name`, or an error that lists the channels there are.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`]: `no channel "NAME" (the octex has diffuse, height)`.
    pub fn require_channel(&self, name: &str) -> Result<usize> {
        self.channel_index(name).ok_or_else(|| {
            let names: Vec<&str> = self.channels.iter().map(|c| c.desc.name.as_str()).collect();
            Error::InvalidParameter(format!("no channel {name:?} (the octex has {})", names.join(", ")))
        })
    }

    /// Removes the channel called `name` and returns its descriptor. The other channels keep
    /// their order, samples and filtered samples.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when there is no such channel, or it is the last one (an
    /// octex holds at least one channel).
    pub fn remove_channel(&mut self, name: &str) -> Result<ChannelDesc> {
        let c = self.require_channel(name)?;
        if self.channels.len() == 1 {
            return Err(Error::InvalidParameter(format!(
                "cannot remove channel {name:?}: it is the only one, and an octex holds at least one"
            )));
        }
        let range = self.extra_range(c);
        for extras in self.extras.values_mut().chain(self.dir_filtered.values_mut()) {
            for e in extras {
                e.data.drain(range.clone());
            }
        }
        Ok(self.channels.remove(c).desc)
    }

    /// Renames channel `old` to `new`. Renaming a channel to its own name does nothing.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when there is no channel `old`, another channel is called
    /// `new`, or `new` is empty or longer than 255 bytes (what the file holds; the stricter
    /// rule for new names, [`check_channel_name`](super::check_channel_name), is the caller's
    /// to apply).
    pub fn rename_channel(&mut self, old: &str, new: &str) -> Result<()> {
        let c = self.require_channel(old)?;
        if old == new {
            return Ok(());
        }
        if new.is_empty() || new.len() > super::MAX_CHANNEL_NAME_BYTES {
            return Err(Error::InvalidParameter(format!("channel name {new:?} must be 1 to 255 bytes")));
        }
        if self.channel_index(new).is_some() {
            return Err(Error::InvalidParameter(format!("cannot rename {old:?}: a channel {new:?} already exists")));
        }
        self.channels[c].desc.name = new.to_string();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use crate::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke, StrokePoint};
    use crate::{mesh, ChannelDesc, Octex, Surface};

    /// A wing (thin: normal-tagged extras appear) with three channels, painted on the middle
    /// one from above and below so that extras hold distinct values in every channel.
    fn painted_wing() -> (Octex, Surface) {
        let m = mesh::builtin("wing").unwrap();
        let surface = Surface::new(&m);
        let chans = vec![
            ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]),
            ChannelDesc::scalar("height", 0.0),
            ChannelDesc::color("spec", [0.2, 0.2, 0.2]),
        ];
        let tex = Octex::new(&surface, chans).unwrap();
        let mut s = Session::with_undo_budget(tex, surface.clone(), 0);
        let b = surface.bounds();
        let c = b.center();
        let d = b.extent().max_element();
        for (k, (side, ch, color)) in [
            (1.0, "diffuse", BrushColor::Rgb([1.0, 0.0, 0.0])),
            (-1.0, "diffuse", BrushColor::Rgb([0.0, 0.0, 1.0])),
            (1.0, "height", BrushColor::Scalar(0.75)),
            (-1.0, "spec", BrushColor::Rgb([0.0, 1.0, 0.0])),
        ]
        .into_iter()
        .enumerate()
        {
            // The wing is thin in y: look straight down at the top, or up at the bottom.
            let cam = Camera::new(c + Vec3::new(0.1 * d, side * 1.5 * d, 0.0), c, Vec3::Z, 256, 256);
            let stroke = Stroke {
                brush: Brush { channel: ch.into(), color, radius: 60.0 + 10.0 * k as f32, ..Brush::default() },
                points: vec![
                    StrokePoint { x: 100.0, y: 128.0, pressure: 1.0 },
                    StrokePoint { x: 160.0, y: 128.0, pressure: 1.0 },
                ],
                mirror: None,
                pieces: Vec::new(),
            };
            s.apply_stroke(&cam, &stroke, &Settings::default()).unwrap();
        }
        (s.into_octex(), surface)
    }

    /// Every sample (primary and tagged) of channel `c`, by node, as stored bytes.
    fn column(t: &Octex, c: usize) -> (Vec<u8>, Vec<Vec<u8>>) {
        let mut extras: Vec<(u32, Vec<u8>)> = t
            .extras
            .iter()
            .map(|(&n, es)| {
                let r = t.extra_range(c);
                (n, es.iter().flat_map(|e| e.data[r.clone()].to_vec()).collect())
            })
            .collect();
        extras.sort();
        (t.channels[c].values.to_vec(), extras.into_iter().map(|x| x.1).collect())
    }

    #[test]
    fn removing_a_channel_keeps_the_others_bit_for_bit() {
        let (t, surface) = painted_wing();
        assert!(
            t.extras.values().next().is_some(),
            "the wing must have normal-tagged samples for this test to mean anything"
        );
        let before_d = column(&t, 0);
        let before_s = column(&t, 2);
        let mut r = t.clone();
        let gone = r.remove_channel("height").unwrap();
        assert_eq!(gone.name, "height");
        r.validate().unwrap();
        assert_eq!(r.channels().iter().map(|c| c.name.as_str()).collect::<Vec<_>>(), ["diffuse", "spec"]);
        assert_eq!(column(&r, 0), before_d);
        assert_eq!(column(&r, 1), before_s);
        assert_eq!(r.nodes, t.nodes);
        assert_eq!(r.normals, t.normals);
        // Lookups of the kept channels agree with the original tree everywhere, before and
        // after a trip through the file (which renumbers slots breadth first).
        let mut back =
            crate::io::from_bytes(&crate::io::to_bytes(&r).unwrap(), std::path::Path::new("mem.otx")).unwrap();
        // A file does not store the surface each normal-tagged sample stands for (lookups
        // without a normal and filtered samples weigh by it): whoever reads one with its
        // model computes it, as sessions, render and sample do. Filtered samples are rebuilt
        // from the file's 16-bit area shares, so they may differ by one 8-bit step where the
        // weights round differently (the tree's own lookups above are exact).
        back.update_sample_areas(&surface);
        let near =
            |a: crate::Value, b: crate::Value| a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1.0 / 255.0 + 1e-6);
        let (pr, pb, pt) = (r.pack(), back.pack(), t.pack());
        let b = t.root_cell();
        let mut differ = 0;
        for i in 0..400u32 {
            let f = |k: u32| ((i * 7919 + k * 104_729) % 1000) as f32 / 1000.0;
            let p = b.min + (b.max - b.min) * Vec3::new(f(1), f(2), f(3));
            for n in [Some(Vec3::Y), Some(-Vec3::Y), None] {
                for (kept, orig) in [(0, 0), (1, 2)] {
                    assert_eq!(pr.lookup(p, n, kept), pt.lookup(p, n, orig));
                    let (got, want) = (pb.lookup(p, n, kept), pt.lookup(p, n, orig));
                    assert!(near(got, want), "{got:?} vs {want:?} at {p} {n:?}");
                    differ += (pt.lookup(p, n, orig) != t.channel(orig).default) as u32;
                }
            }
        }
        assert!(differ > 0, "some of the points checked must be painted");
    }

    #[test]
    fn the_last_channel_and_unknown_names_cannot_be_removed() {
        let (mut t, _) = painted_wing();
        let e = t.remove_channel("bump").unwrap_err().to_string();
        assert!(e.contains("no channel \"bump\"") && e.contains("diffuse, height, spec"), "{e}");
        t.remove_channel("diffuse").unwrap();
        t.remove_channel("spec").unwrap();
        let e = t.remove_channel("height").unwrap_err().to_string();
        assert!(e.contains("only one"), "{e}");
        assert_eq!(t.channel_count(), 1);
        t.validate().unwrap();
    }

    #[test]
    fn rename_keeps_samples_and_refuses_clashes() {
        let (t, _) = painted_wing();
        let mut r = t.clone();
        r.rename_channel("spec", "specular").unwrap();
        assert_eq!(r.channel_index("specular"), Some(2));
        assert_eq!(r.channel_index("spec"), None);
        assert_eq!(column(&r, 2), column(&t, 2));
        assert!(r.rename_channel("specular", "diffuse").unwrap_err().to_string().contains("already exists"));
        assert!(r.rename_channel("nope", "x").unwrap_err().to_string().contains("no channel \"nope\""));
        assert!(r.rename_channel("height", "").is_err());
        assert!(r.rename_channel("height", &"h".repeat(256)).is_err());
        r.rename_channel("height", "height").unwrap();
        r.validate().unwrap();
    }
}
