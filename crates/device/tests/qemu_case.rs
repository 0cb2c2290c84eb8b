//! The QEMU firmware's golden case (firmware/qemu/src/case.rs): scenarios/fig4.json as
//! sea-experiment parses it (the firmware's build.rs writes those values; the native run parses
//! the file) but for the plant's integrator.

extern crate alloc;

#[allow(dead_code)]
#[path = "../../../firmware/qemu/src/case.rs"]
mod case;

#[test]
fn firmware_case_is_fig4_but_for_the_integrator() {
    let e = sea_experiment::builtin("fig4").unwrap();
    let c = case::Case::of(e.clone()).for_firmware();
    assert_eq!(c.nominal, e.nominal);
    // All of fig4's plant but its integrator: the firmware keeps RK4 x10 (ROS3P's friction
    // tables do not fit its heap).
    let mut plant = e.plant.clone();
    assert_ne!(plant.integrator, sea_core::plant::Integrator::Rk4);
    plant.integrator = sea_core::plant::Integrator::Rk4;
    plant.substeps = 10;
    assert_eq!(c.plant, plant);
    assert_eq!(c.controller, e.controller);
    assert_eq!(c.reference, e.reference);
    assert_eq!(c.disturbances, e.disturbances);
    assert!(case::SECONDS <= e.duration_s);
}

#[test]
fn firmware_bad_settings_are_each_refused_by_the_core() {
    let c = case::Case::of(sea_experiment::builtin("fig4").unwrap()).for_firmware();
    for bad in case::bad_controllers(&c.controller) {
        let core_refuses = bad.validate().is_err();
        let ts_differs = bad.ts_s != c.controller.ts_s;
        assert!(core_refuses != ts_differs, "{bad:?}");
    }
}
