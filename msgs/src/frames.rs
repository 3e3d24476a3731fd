//! Camera frames between processes: `<prefix>/camera/frames`, a slice of 8-bit grey pixels
//! (`[u8]`, row-major, `width × height`) behind a [`FrameHeader`] user header, with a wake-up
//! event for the perception process. Frames are large (up to [`MAX_FRAME_BYTES`]), so the
//! service keeps few of them (history 1, subscriber buffer ≤ [`FRAME_BUFFER`]) and readers
//! copy the pixels straight out of shared memory into their own buffer.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::Header;
use crate::ipc::{Ipc, IpcError, MAX_PUBLISHERS, MAX_SUBSCRIBERS, Svc, err};

/// Topic name under the prefix (camera 0's).
pub const FRAMES: &str = CAMERA_FRAMES[0];
/// Each camera's frame topic: `camera/frames` for camera 0, `camera/<k>/frames` for the others.
pub const CAMERA_FRAMES: [&str; crate::topics::MAX_CAMERAS] = [
    "camera/frames",
    "camera/1/frames",
    "camera/2/frames",
    "camera/3/frames",
    "camera/4/frames",
    "camera/5/frames",
    "camera/6/frames",
    "camera/7/frames",
];
/// Largest frame: 1280 × 720 grey.
pub const MAX_FRAME_BYTES: usize = 1280 * 720;
/// Frames a subscriber keeps (the newest wins; older ones are counted as dropped).
pub const FRAME_BUFFER: usize = 2;

/// What travels with a frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("hrc::FrameHeader/v1")]
pub struct FrameHeader {
    /// Header; `Stage::Capture` is the exposure, `Stage::CameraOut` the publication.
    pub header: Header,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
}

type Factory =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], FrameHeader>;

fn service_name(ipc: &Ipc, camera: usize) -> Result<String, IpcError> {
    let topic = CAMERA_FRAMES.get(camera).ok_or_else(|| IpcError {
        what: "frame topic".into(),
        detail: format!(
            "camera {camera}: at most {} cameras",
            crate::topics::MAX_CAMERAS
        ),
    })?;
    Ok(format!("{}/{topic}", ipc.prefix()))
}

fn service(ipc: &Ipc, name: &str) -> Result<Factory, IpcError> {
    let sn = ServiceName::new(name).map_err(|e| err(format!("service name {name}"))(&e))?;
    ipc.node()
        .service_builder(&sn)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .history_size(1)
        .subscriber_max_buffer_size(FRAME_BUFFER)
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(MAX_PUBLISHERS + MAX_SUBSCRIBERS + 2)
        .open_or_create()
        .map_err(|e| err(format!("service {name}"))(&e))
}

/// Publishes frames.
#[derive(Debug)]
pub struct FramePub {
    publisher: Publisher<Svc, [u8], FrameHeader>,
    notifier: Notifier<Svc>,
    seq: u64,
}

impl FramePub {
    /// A frame publisher of camera 0.
    pub fn new(ipc: &Ipc) -> Result<Self, IpcError> {
        Self::for_camera(ipc, 0)
    }

    /// A frame publisher of camera `camera` (its own topic, [`CAMERA_FRAMES`]).
    pub fn for_camera(ipc: &Ipc, camera: usize) -> Result<Self, IpcError> {
        let name = service_name(ipc, camera)?;
        let publisher = service(ipc, &name)?
            .publisher_builder()
            .initial_max_slice_len(MAX_FRAME_BYTES)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| err("frame publisher")(&e))?;
        let notifier = ipc
            .event_service(&name)?
            .notifier_builder()
            .create()
            .map_err(|e| err("frame notifier")(&e))?;
        Ok(Self {
            publisher,
            notifier,
            seq: 0,
        })
    }

    /// Send `pixels` (`width × height` bytes) with `header` (its `seq` is set here); returns
    /// the sequence number used.
    pub fn send(&mut self, mut header: FrameHeader, pixels: &[u8]) -> Result<u64, IpcError> {
        let n = header.width as usize * header.height as usize;
        if n == 0 || n != pixels.len() || n > MAX_FRAME_BYTES {
            return Err(IpcError {
                what: "frame".into(),
                detail: format!(
                    "{}x{} frame with {} bytes (at most {MAX_FRAME_BYTES})",
                    header.width,
                    header.height,
                    pixels.len()
                ),
            });
        }
        let seq = self.seq;
        header.header.seq = seq;
        let mut sample = self
            .publisher
            .loan_slice_uninit(n)
            .map_err(|e| err("frame loan")(&e))?;
        *sample.user_header_mut() = header;
        sample
            .write_from_slice(pixels)
            .send()
            .map_err(|e| err("frame send")(&e))?;
        self.notifier
            .notify()
            .map_err(|e| err("frame notify")(&e))?;
        self.seq += 1;
        Ok(seq)
    }
}

/// Receives frames.
#[derive(Debug)]
pub struct FrameSub {
    subscriber: Subscriber<Svc, [u8], FrameHeader>,
    listener: Listener<Svc>,
}

impl FrameSub {
    /// A frame subscriber of camera 0 with its wake-up listener.
    pub fn new(ipc: &Ipc) -> Result<Self, IpcError> {
        Self::for_camera(ipc, 0)
    }

    /// A frame subscriber of camera `camera` with its wake-up listener.
    pub fn for_camera(ipc: &Ipc, camera: usize) -> Result<Self, IpcError> {
        let name = service_name(ipc, camera)?;
        let subscriber = service(ipc, &name)?
            .subscriber_builder()
            .buffer_size(FRAME_BUFFER)
            .create()
            .map_err(|e| err("frame subscriber")(&e))?;
        let listener = ipc
            .event_service(&name)?
            .listener_builder()
            .create()
            .map_err(|e| err("frame listener")(&e))?;
        Ok(Self {
            subscriber,
            listener,
        })
    }

    /// The newest frame: its header, with the pixels copied into `pixels` (resized). Older
    /// unread frames are skipped; `skipped` counts them. `None` when nothing is new.
    pub fn latest(
        &self,
        pixels: &mut Vec<u8>,
        skipped: &mut u64,
    ) -> Result<Option<FrameHeader>, IpcError> {
        let mut last = None;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| err("frame receive")(&e))?
        {
            if last.is_some() {
                *skipped += 1;
            }
            let h = *s.user_header();
            pixels.clear();
            pixels.extend_from_slice(s.payload());
            last = Some(h);
        }
        Ok(last)
    }

    /// The listener to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }

    /// Consume pending wake-up events.
    pub fn clear_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Stage;

    #[test]
    fn frames_cross_with_header_and_newest_wins() {
        let prefix = format!("hrc_test_frames_{}", std::process::id());
        let ipc = Ipc::new("frames_test", &prefix).unwrap();
        let mut tx = FramePub::new(&ipc).unwrap();
        let rx = FrameSub::new(&ipc).unwrap();
        let (w, h) = (64u32, 48u32);
        let mut px = vec![0u8; (w * h) as usize];
        for k in 0..3u8 {
            px.iter_mut()
                .enumerate()
                .for_each(|(i, p)| *p = (i as u8).wrapping_add(k));
            let mut hd = FrameHeader {
                width: w,
                height: h,
                ..Default::default()
            };
            hd.header.stamp(Stage::Capture, 1000 + k as u64);
            assert_eq!(tx.send(hd, &px).unwrap(), k as u64);
        }
        let (mut got, mut skipped) = (Vec::new(), 0);
        let hd = rx.latest(&mut got, &mut skipped).unwrap().unwrap();
        // The subscriber keeps FRAME_BUFFER frames: frame 0 fell out, frame 1 was skipped.
        assert_eq!((hd.header.seq, skipped), (2, 1));
        assert_eq!(hd.header.at(Stage::Capture), Some(1002));
        assert_eq!(got, px);
        assert!(rx.latest(&mut got, &mut skipped).unwrap().is_none());
        // Wrong sizes are refused before anything is sent.
        let bad = FrameHeader {
            width: w,
            height: h + 1,
            ..Default::default()
        };
        assert!(tx.send(bad, &px).is_err());
        let huge = FrameHeader {
            width: 2000,
            height: 2000,
            ..Default::default()
        };
        assert!(tx.send(huge, &vec![0; 4_000_000]).is_err());
        assert!(rx.latest(&mut got, &mut skipped).unwrap().is_none());
        // Camera 1 has its own topic: its frames never reach camera 0's readers.
        let mut tx1 = FramePub::for_camera(&ipc, 1).unwrap();
        let rx1 = FrameSub::for_camera(&ipc, 1).unwrap();
        let hd = FrameHeader {
            width: w,
            height: h,
            ..Default::default()
        };
        tx1.send(hd, &px).unwrap();
        assert!(rx.latest(&mut got, &mut skipped).unwrap().is_none());
        assert!(rx1.latest(&mut got, &mut skipped).unwrap().is_some());
        let e = FrameSub::for_camera(&ipc, crate::topics::MAX_CAMERAS).unwrap_err();
        assert!(e.to_string().contains("at most 8 cameras"), "{e}");
    }
}
