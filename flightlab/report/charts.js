// Build the page's figures with BokehJS from the chart data embedded as JSON
// (flightlab/report/interactive.py writes it; flightlab/report/charts.py describes it).
(function () {
  "use strict";
  const spec = JSON.parse(document.getElementById("flightlab-charts").textContent);
  const P = Bokeh.Plotting, M = Bokeh.Models;

  // the sources, packed by interactive.pack_sources: per column [offset, count, low, step], into
  // one deflated array: spec.codes 16-bit code differences (all low bytes, then all high bytes)
  // for the quantised columns, then float32 values for the exact ones (step null)
  const GAP = 0xffff;
  let sources = {};

  async function unpack() {
    const deflated = Uint8Array.from(atob(spec.data), (c) => c.charCodeAt(0));
    const stream = new Blob([deflated]).stream().pipeThrough(new DecompressionStream("deflate"));
    const bytes = new Uint8Array(await new Response(stream).arrayBuffer()), high = spec.codes;
    const floats = new Float32Array(bytes.slice(2 * spec.codes).buffer);
    const out = {};
    for (const [name, columns] of Object.entries(spec.sources)) {
      const data = {};
      for (const [column, [offset, count, low, step]] of Object.entries(columns)) {
        if (step === null) {
          data[column] = floats.slice(offset, offset + count);
          continue;
        }
        const values = new Float32Array(count);
        let code = 0;
        for (let i = 0; i < count; i++) {
          code = (code + (bytes[offset + i] | (bytes[high + offset + i] << 8))) & 0xffff;
          values[i] = code === GAP ? NaN : low + code * step;
        }
        data[column] = values;
      }
      out[name] = new M.ColumnDataSource({data: data});
    }
    return out;
  }

  // the legend's rows (LEGEND_COLUMNS entries a row) sit above the first panel
  const LEGEND_COLUMNS = 3;
  const legendItems = (chart) => new Set(chart.panels.flatMap((p) => p.lines.map((l) => l.label).filter((l) => l))).size;
  const legendHeight = (chart) => 57 + 35 * Math.max(0, Math.ceil(legendItems(chart) / LEGEND_COLUMNS) - 1);

  function panel(chart, index, xRange) {
    const path = chart.equal_aspect, row = chart.layout === "row";
    const options = {
      // the first panel also holds the legend and the last the x-axis label: equal plotting frames
      height: path ? 460 : (row ? Math.round(chart.panel_height * 1.4) + 70 : chart.panel_height
        + (index === 0 ? legendHeight(chart) : 0) + (index === chart.panels.length - 1 ? 23 : 0)),
      sizing_mode: "stretch_width", min_border_left: 70, name: chart.key + "-p" + index,
      tools: path ? "box_zoom,pan,wheel_zoom,reset" : "xbox_zoom,xpan,box_zoom,xwheel_zoom,reset",
      match_aspect: path,
      x_axis_label: (row || index === chart.panels.length - 1) ? chart.xlabel : null,
      y_axis_label: chart.panels[index].ylabel, title: chart.panels[index].title || null,
    };
    if (xRange && !row) options.x_range = xRange;
    const fig = P.figure(options);
    fig.toolbar.logo = null;
    // fixed category ticks; the overrides are keyed by the tick's number, as a Map
    const categories = (axis, ticks) => {
      axis.ticker = new M.FixedTicker({ticks: ticks.map((t) => t[0])});
      axis.major_label_overrides = new Map(ticks);
    };
    if (chart.xticks) categories(fig.xaxis, chart.xticks);
    const yticks = chart.panels[index].yticks;
    if (yticks) {
      categories(fig.yaxis, yticks);
      const ys = yticks.map((t) => t[0]);
      fig.y_range = new M.Range1d({start: Math.min(...ys) - 0.5, end: Math.max(...ys) + 0.5});
    }
    return fig;
  }

  function draw(chart) {
    const plots = [], items = new Map();
    let xRange = null;
    chart.panels.forEach((p, index) => {
      const fig = panel(chart, index, xRange);
      xRange = xRange || fig.x_range;
      const hovered = [];
      for (const line of p.lines) {
        const args = {x: {field: line.x}, y: {field: line.y}, source: sources[line.source], name: line.label || ""};
        let renderer;
        if (line.kind === "points") {
          renderer = fig.scatter(Object.assign(args, {color: line.color, size: line.marker === "circle" ? 6 : 9,
            marker: line.marker}));
        } else if (line.kind === "image") {
          // cells centred on the x and y columns, z row by row along y: one 2-D array as BokehJS's ndarray
          const data = sources[line.source].data, xs = data[line.x], ys = data[line.y], grid = data[line.z].slice();
          const dx = xs.length > 1 ? xs[1] - xs[0] : 1, dy = ys.length > 1 ? ys[1] - ys[0] : 1;
          grid.shape = [ys.length, xs.length];
          grid.dimension = 2;
          const finite = grid.filter(Number.isFinite);
          const mapper = new M.LinearColorMapper({palette: Bokeh.Palettes.viridis(256),
            low: Math.min(...finite), high: Math.max(...finite)});
          renderer = fig.image({image: [grid], x: [xs[0] - dx / 2], y: [ys[0] - dy / 2], dw: [dx * xs.length],
            dh: [dy * ys.length], color_mapper: mapper, level: "image", name: line.label || ""});
        } else if (line.kind === "patch") {
          renderer = fig.patch(Object.assign(args, {fill_color: line.color, line_alpha: 0, level: "underlay"}));
        } else {
          Object.assign(args, {line_color: line.color, line_dash: line.dash, line_width: line.width});
          renderer = line.kind === "step" ? fig.step(Object.assign(args, {mode: "after"})) : fig.line(args);
        }
        if (line.key) renderer.tags = [line.key];
        if (line.hover) hovered.push(renderer);
        if (line.label) {
          if (!items.has(line.label)) items.set(line.label, []);
          items.get(line.label).push(renderer);
        }
      }
      if (hovered.length) {
        fig.add_tools(new M.HoverTool({renderers: hovered,
          tooltips: [["", "$name"], ["x", "$x{0.000}"], ["y", "$y{0.000}"]]}));
      }
      plots.push(fig);
    });
    if (items.size) {
      const legend = new M.Legend({
        items: Array.from(items, ([label, renderers]) => new M.LegendItem({label: label, renderers: renderers})),
        click_policy: "hide", orientation: "horizontal", location: "top_left", label_text_font_size: "8pt",
        spacing: 12, ncols: Math.min(items.size, LEGEND_COLUMNS),
      });
      plots[0].add_layout(legend, "above");
    }
    const grid = P.gridplot(chart.layout === "row" ? [plots] : plots.map((p) => [p]),
      {sizing_mode: "stretch_width", toolbar_location: "right", merge_tools: true});
    grid.name = chart.key;
    // dragging across a panel zooms its time axis (box zoom for maps)
    const base = (tool) => (tool.tools ? tool.tools[0] : tool);
    const zooms = grid.toolbar.tools.filter((tool) => base(tool) instanceof M.BoxZoomTool);
    const zoom = zooms.find((tool) => base(tool).dimensions === "width") || zooms[0];
    if (zoom) grid.toolbar.active_drag = zoom;
    return grid;
  }

  // one document for the whole page: figures share their sources
  window.flightlabCharts = unpack().then((unpacked) => {
    sources = unpacked;
    const doc = new Bokeh.Document();
    const targets = spec.charts.map((chart) => {
      doc.add_root(draw(chart));
      return document.getElementById(chart.key + "-chart");
    });
    window.flightlabDocument = doc;
    return Bokeh.embed.add_document_standalone(doc, targets[0], targets);
  });
})();
