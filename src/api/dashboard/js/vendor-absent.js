// Served as /assets/vendor/libs.js when this binary was built without the dashboard's
// npm libraries (src/api/dashboard/dist/ was empty: see build.rs and
// scripts/dashboard_libs.sh). The page then draws the scene graph with its own SVG
// layout and the fleet plots as plain SVG lines.
export const available = false;
export const note = 'The graph and chart libraries are not bundled into this build: simple drawing shown (run scripts/dashboard_libs.sh and rebuild for the full graph view).';
