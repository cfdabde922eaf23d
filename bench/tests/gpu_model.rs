//! The native GPU model bench end to end on the machine's Vulkan adapter
//! (lavapipe where there is no GPU): the quick plan measures, fits both
//! models, writes every file, and its raw JSON fits again to the same model
//! through the path the browser's measurements take.

use trompe_bench::gpu::{run, Options};

#[test]
fn quick_native_run_fits_both_models_and_writes_the_appendix_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_path_buf();
    let report = run(&Options { quick: true, out_dir: out.clone(), ..Default::default() })
        .expect("a Vulkan adapter (lavapipe: mesa-vulkan-drivers, libvulkan1)");
    assert_eq!(report.devices.len(), 1);
    let d = &report.devices[0];
    for f in [&d.max_model, &d.additive_model] {
        assert!(f.alpha_s.is_finite() && f.alpha_s > 0.0, "{f:?}");
        assert!(f.beta_s.is_finite() && f.beta_s > 0.0, "{f:?}");
        assert!(f.rms_relative.is_finite(), "{f:?}");
    }
    let p = &d.pixel_s;
    for cost in [p.plain, p.textured, p.blended, p.textured_blended] {
        assert!(cost.is_finite() && cost > 0.0, "{p:?}");
    }

    let md = std::fs::read_to_string(out.join("gpu_model.md")).unwrap();
    assert!(md.contains(&format!("## {}", d.device)), "{md}");
    let rows = std::fs::read_to_string(out.join("gpu_triangles.csv")).unwrap().lines().count();
    assert_eq!(rows, 1 + d.measured.triangles.len());
    for plot in ["gpu_fill_rate_wgpu.svg", "gpu_triangle_rate_wgpu.svg"] {
        let svg = std::fs::read_to_string(out.join(plot)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("max model"), "{plot}");
    }

    let again =
        run(&Options { out_dir: out.join("refit"), browser: Some(out.join("gpu_wgpu.json")), skip_native: true, ..Default::default() })
            .unwrap();
    let e = &again.devices[0];
    assert_eq!((e.max_model.alpha_s, e.additive_model.beta_s), (d.max_model.alpha_s, d.additive_model.beta_s));
}
