// Entry of the dashboard's library bundle (esbuild, `npm run build` in this folder): the
// graph library with its compound-node layout, and the chart library. The bundle is
// written to dist/libs.js, embedded by build.rs and served as /assets/vendor/libs.js;
// without it the server serves js/vendor-absent.js under that name instead.
import cytoscape from 'cytoscape';
import fcose from 'cytoscape-fcose';
import uPlot from 'uplot';

cytoscape.use(fcose);

export const available = true;
export { cytoscape, uPlot };
