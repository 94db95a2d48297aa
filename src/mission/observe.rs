//! Observers: whatever watches the loop (a progress line, a trace, frames
//! written to disk, a recording). The library prints nothing; the caller
//! chooses the observers and hands them to `Mission::step_with`.

use super::{Mission, MissionError, Report, Tick};
use crate::control::Phase;
use crate::error::Error;
use crate::localization::SourceKind;
use crate::render::{Frame, Renderer, frame_stem};
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// Watches a mission. Every method has a default that does nothing; an
/// error stops the mission's step with it.
pub trait Observer {
    /// Camera frame `frame` was exposed now.
    fn exposed(&mut self, _mission: &Mission, _frame: u64) -> Result<(), MissionError> {
        Ok(())
    }

    /// The fix of frame `frame` arrived; `image` is the frame where the
    /// source rendered one.
    fn fixed(
        &mut self,
        _mission: &Mission,
        _frame: u64,
        _image: Option<&Frame>,
    ) -> Result<(), MissionError> {
        Ok(())
    }

    /// A control tick ended.
    fn tick(&mut self, _mission: &Mission, _tick: &Tick) -> Result<(), MissionError> {
        Ok(())
    }

    /// The mission ended with `report`.
    fn finished(&mut self, _mission: &Mission, _report: &Report) -> Result<(), MissionError> {
        Ok(())
    }
}

/// A progress line's content.
#[derive(Clone, Debug)]
pub struct Progress {
    pub time: f64,
    pub action: usize,
    pub actions: usize,
    pub phase: Phase,
    pub markers_in_view: usize,
    pub certainty: f64,
}

impl Progress {
    pub fn of(mission: &Mission) -> Progress {
        Progress {
            time: mission.time(),
            action: mission.actions_finished(),
            actions: mission.actions().len(),
            phase: mission.executor().phase(),
            markers_in_view: mission.markers_in_view(),
            certainty: mission.estimate().map_or(0.0, |e| e.certainty),
        }
    }
}

/// Calls a function about once every `period` simulated seconds.
pub struct Every<F> {
    period: f64,
    next: f64,
    call: F,
}

impl<F: FnMut(&Mission)> Every<F> {
    pub fn new(period: f64, call: F) -> Every<F> {
        Every {
            period,
            next: 0.0,
            call,
        }
    }
}

impl<F: FnMut(&Mission)> Observer for Every<F> {
    fn tick(&mut self, mission: &Mission, _tick: &Tick) -> Result<(), MissionError> {
        if mission.time() >= self.next {
            self.next = mission.time() + self.period;
            (self.call)(mission);
        }
        Ok(())
    }
}

/// Writes every camera frame as `DIR/frame_NNNNNN.png`: the rendered
/// source's own frames when its fix arrives, or for another source a frame
/// rendered at each exposure. `during` keeps only the frames of some
/// actions (by index, from 0, as the report and the messages number them).
pub struct FrameWriter {
    dir: PathBuf,
    video: Option<Renderer>,
    actions: Option<RangeInclusive<usize>>,
}

impl FrameWriter {
    /// Creates `dir` if need be, and a renderer where the mission's source
    /// renders none.
    pub fn new(mission: &Mission, dir: &Path) -> Result<FrameWriter, MissionError> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let video = match mission.config().localization {
            SourceKind::Rendered => None,
            SourceKind::Projected | SourceKind::Oracle => Some(mission.renderer()?),
        };
        Ok(FrameWriter {
            dir: dir.to_path_buf(),
            video,
            actions: None,
        })
    }

    /// Only the frames taken while one of `actions` runs (indices from 0).
    pub fn during(mut self, actions: RangeInclusive<usize>) -> FrameWriter {
        self.actions = Some(actions);
        self
    }

    fn wanted(&self, mission: &Mission) -> bool {
        let running = mission.actions_finished();
        self.actions.as_ref().is_none_or(|a| a.contains(&running))
    }
}

fn write_frame(dir: &Path, frame: u64, image: &Frame) -> Result<(), MissionError> {
    let path = dir.join(format!("{}.png", frame_stem(frame)));
    crate::io::write_atomic(&path, &image.png())?;
    Ok(())
}

impl Observer for FrameWriter {
    fn exposed(&mut self, mission: &Mission, frame: u64) -> Result<(), MissionError> {
        if !self.wanted(mission) {
            return Ok(());
        }
        let Some(video) = &mut self.video else {
            return Ok(());
        };
        let twin = mission.twin();
        let (p, q) = twin.camera_pose();
        let image = video.render(twin, &p, &q, frame, mission.time())?;
        write_frame(&self.dir, frame, &image)
    }

    fn fixed(
        &mut self,
        mission: &Mission,
        frame: u64,
        image: Option<&Frame>,
    ) -> Result<(), MissionError> {
        match (&self.video, image) {
            (None, Some(image)) if self.wanted(mission) => write_frame(&self.dir, frame, image),
            _ => Ok(()),
        }
    }
}
