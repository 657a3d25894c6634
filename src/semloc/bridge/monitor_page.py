"""The single page that ``semloc monitor`` serves on localhost (no external assets).

It polls ``/api/state`` (MonitorClient.snapshot()) twice a second and draws,
per robot, plots in the style of the paper's figures: stacked P(S) / scene /
P(S^G) columns over time (Fig. 6), node bars without and with semantics
(Fig. 7), and the MAP node probability over time (Fig. 8).
"""

PAGE = r"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>semloc monitor</title>
<style>
 body{font-family:DejaVu Sans,Helvetica,Arial,sans-serif;margin:0;background:#f4f5f2;color:#222}
 header{background:#1f3b2c;color:#fff;padding:8px 16px;display:flex;gap:24px;align-items:baseline}
 header h1{font-size:18px;margin:0} header span{font-size:13px;opacity:.85}
 .robot{background:#fff;margin:10px;padding:10px 14px;border-radius:6px;box-shadow:0 1px 3px #0002}
 .top{display:flex;flex-wrap:wrap;gap:18px;align-items:baseline}
 .top h2{margin:0;font-size:20px} .big{font-size:18px;font-weight:bold}
 .badge{padding:2px 8px;border-radius:10px;color:#fff;font-size:12px}
 .ok{background:#2e8b57}.stale{background:#d08c00}.gone,.unknown{background:#b22222}.waiting{background:#777}
 .grid{display:grid;grid-template-columns:1fr 1fr;gap:8px;margin-top:8px}
 .panel h3{font-size:13px;margin:4px 0;color:#444;font-weight:normal}
 canvas{width:100%;height:190px;background:#fcfcfa;border:1px solid #ddd}
 table{border-collapse:collapse;font-size:12px} td,th{padding:1px 8px;text-align:right;border-bottom:1px solid #eee}
 th{text-align:left;color:#555;font-weight:normal} .err{color:#b22222} .health{font-size:12px;margin-top:6px}
 #none{margin:40px;font-size:18px;color:#666}
</style></head><body>
<header><h1>semloc monitor</h1><span id="clock">connecting…</span><span id="count"></span></header>
<div id="robots"><div id="none">Waiting for robots (liveliness <code>semloc/*/alive</code>)…</div></div>
<script>
const LIGHT="#9fd89f", DARK="#1e7b34";
const SCENE_COLORS={laboratory:"#2ca02c",lab:"#2ca02c",garage:"#e6c300",classroom:"#1f77b4"};
const PALETTE=["#2ca02c","#e6c300","#1f77b4","#d62728","#9467bd","#8c564b","#e377c2","#7f7f7f","#17becf","#bcbd22"];
function sceneColor(name,i){return SCENE_COLORS[name]||PALETTE[i%PALETTE.length];}
function supColors(r){ // colour of each supernode: the colour of its scene label
  const ids=(r.supernodes||{}).ids||[], scenes=r.scenes||[], labels=r.labels||[];
  return ids.map((id,i)=>{const lab=labels[i]||(scenes.includes(id)?id:null)||(r.pose&&r.pose.supernode===id?r.pose.scene_label:null);
    const k=lab?scenes.indexOf(lab):-1; return lab?sceneColor(lab,k<0?i:k):PALETTE[(i+3)%PALETTE.length];});}
function ctx2(c){const d=window.devicePixelRatio||1,w=c.clientWidth,h=c.clientHeight;
  if(c.width!==w*d){c.width=w*d;c.height=h*d;} const g=c.getContext("2d");g.setTransform(d,0,0,d,0,0);g.clearRect(0,0,w,h);return [g,w,h];}
function axes(g,w,h,L,B,ymax,T=6){g.strokeStyle="#999";g.fillStyle="#555";g.font="10px sans-serif";g.beginPath();
  g.moveTo(L,T);g.lineTo(L,h-B);g.lineTo(w-4,h-B);g.stroke();
  for(let k=0;k<=4;k++){const v=ymax*k/4,y=h-B-(h-B-T)*k/4;g.fillText(v.toFixed(2),2,y+3);
    g.strokeStyle="#eee";g.beginPath();g.moveTo(L+1,y);g.lineTo(w-4,y);g.stroke();}}
function barsPlot(c,labels,a,b,title){const [g,w,h]=ctx2(c);const L=34,B=18,n=labels.length;if(!n)return;
  const ymax=Math.max(0.05,...a,...(b||[0]))*1.05;axes(g,w,h,L,B,ymax);const bw=(w-L-8)/n;
  for(let i=0;i<n;i++){const x=L+2+i*bw,H=h-B-6;
    g.fillStyle=LIGHT;g.fillRect(x,h-B-H*a[i]/ymax,bw*(b?0.45:0.9),H*a[i]/ymax);
    if(b){g.fillStyle=DARK;g.fillRect(x+bw*0.45,h-B-H*b[i]/ymax,bw*0.45,H*b[i]/ymax);}
    if(n<=40&&(bw>14||i%Math.ceil(14/bw)===0)){g.fillStyle="#333";g.fillText(String(labels[i]).slice(0,Math.max(2,bw/6)),x,h-5);}}
  g.fillStyle=LIGHT;g.fillRect(w-150,8,10,10);g.fillStyle="#333";g.fillText("without semantics",w-136,17);
  if(b){g.fillStyle=DARK;g.fillRect(w-150,22,10,10);g.fillStyle="#333";g.fillText("with semantics",w-136,31);}}
function stackedPlot(c,r){const [g,w,h]=ctx2(c);const L=34,B=18;const hist=r.sup_history||[];if(!hist.length)return;
  axes(g,w,h,L,B,1,20);const cols=supColors(r),scenes=r.scenes||[];const n=hist.length,gw=(w-L-8)/n,H=h-B-20;
  hist.forEach((e,t)=>{const [st,p,pg,sc]=e;const series=[[p,cols],[sc,(sc||[]).map((_,k)=>sceneColor(scenes[k],k))],[pg,cols]];
    g.fillStyle="#555";
    series.forEach(([v,cc],j)=>{if(!v)return;let y=h-B;const x=L+2+t*gw+j*gw/3.3;
      v.forEach((q,k)=>{const hh=H*q;g.fillStyle=cc[k];g.fillRect(x,y-hh,gw/3.6,hh);y-=hh;});});
    if(t%Math.ceil(n/8)===0){g.fillStyle="#333";g.fillText(st.toFixed(1),L+2+t*gw,h-5);}});
  let x=L+4;((r.supernodes||{}).ids||[]).forEach((id,i)=>{g.fillStyle=cols[i];g.fillRect(x,3,10,10);g.fillStyle="#333";g.fillText(id,x+13,12);x+=13+g.measureText(id).width+10;});}
function linePlot(c,hist){const [g,w,h]=ctx2(c);const L=34,B=18;if(!hist.length)return;axes(g,w,h,L,B,1);
  const t0=hist[0][0],t1=Math.max(hist[hist.length-1][0],t0+1e-6),H=h-B-6,X=t=>L+2+(w-L-10)*(t-t0)/(t1-t0);
  [[1,LIGHT,"without semantics"],[2,DARK,"with semantics"]].forEach(([j,col,name],k)=>{g.strokeStyle=col;g.lineWidth=2;g.beginPath();
    hist.forEach((e,i)=>{const x=X(e[0]),y=h-B-H*e[j];i?g.lineTo(x,y):g.moveTo(x,y);});g.stroke();
    g.fillStyle=col;g.fillRect(w-150,8+k*14,10,10);g.fillStyle="#333";g.fillText(name,w-136,17+k*14);});
  g.lineWidth=1;g.fillStyle="#333";g.fillText("t="+t0.toFixed(1)+" s",L+4,h-5);g.fillText("t="+t1.toFixed(1)+" s",w-60,h-5);}
function esc(s){return String(s==null?"–":s).replace(/[&<>"]/g,c=>({"&":"&amp;","<":"&lt;",">":"&gt;",'"':"&quot;"}[c]));}
function fmt(x,d=3){return x==null?"–":Number(x).toFixed(d);}
function card(r){let el=document.getElementById("robot-"+r.name);
  if(!el){el=document.createElement("div");el.className="robot";el.id="robot-"+r.name;el.innerHTML=`
   <div class="top"><h2>${esc(r.name)}</h2><span class="badge link"></span><span>room <span class="big room"></span></span>
   <span>scene <span class="big scene"></span></span><span>node <span class="big node"></span></span><span class="flags"></span></div>
   <div class="grid">
    <div class="panel"><h3>Node posterior P(s) and P(s<sup>G</sup>) (Fig. 7)</h3><canvas class="c-nodes"></canvas></div>
    <div class="panel"><h3>Supernodes P(S), P(S<sup>G</sup>) and scene P<sub>0</sub>(ξ), P(ξ|O)</h3><canvas class="c-sup"></canvas></div>
    <div class="panel"><h3>Stacked P(S) · scene · P(S<sup>G</sup>) over time (Fig. 6)</h3><canvas class="c-stack"></canvas></div>
    <div class="panel"><h3>Probability of the MAP node over time (Fig. 8)</h3><canvas class="c-map"></canvas></div>
   </div><div class="health"></div>`;
   const none=document.getElementById("none");if(none)none.remove();document.getElementById("robots").appendChild(el);}
  return el;}
function render(s){document.getElementById("clock").textContent=new Date(s.time*1000).toLocaleTimeString();
  document.getElementById("count").textContent=s.robots.length+" robot(s)";
  for(const r of s.robots){const el=card(r);const q=k=>el.querySelector(k);
    q(".link").textContent=r.link;q(".link").className="badge link "+r.link;
    q(".room").textContent=r.pose?r.pose.supernode:"–";
    q(".scene").textContent=r.pose&&r.pose.scene_label?r.pose.scene_label:(r.scene?r.scene.best+" (est.)":"–");
    q(".node").textContent=r.pose?`${r.pose.node} (${fmt(r.pose.p_node,2)})`:"–";
    q(".flags").innerHTML=(r.pose&&r.pose.lost?'<span class="badge gone">LOST</span> ':'')+(r.pose&&r.pose.tie?'<span class="badge stale">tie</span>':'');
    if(r.nodes)barsPlot(q(".c-nodes"),r.nodes.ids,r.nodes.p,r.nodes.p_g);
    if(r.supernodes){const sp=r.supernodes,sc=r.scene;const lab=sp.ids.concat(sc?sc.names.map(n=>"ξ:"+n):[]);
      barsPlot(q(".c-sup"),lab,sp.p.concat(sc?sc.p0:[]),sp.p_g.concat(sc?sc.p:[]));}
    stackedPlot(q(".c-stack"),r);linePlot(q(".c-map"),r.history||[]);
    const st=r.status||{},tele=st.teleop||{};const topics=Object.keys(r.rates);
    q(".health").innerHTML=`<table><tr><th>link</th>${topics.map(t=>`<th>${t}</th>`).join("")}<th>age s</th></tr>
     <tr><th>rx Hz</th>${topics.map(t=>`<td>${fmt(r.rates[t],1)}</td>`).join("")}<td>${fmt(r.age,2)}</td></tr>
     <tr><th>gaps</th>${topics.map(t=>`<td>${(r.gaps||{})[t]||0}</td>`).join("")}<td></td></tr></table>
     <div>pipeline rates: ${esc(JSON.stringify(st.rates||{}))} · rejected: ${esc(JSON.stringify(r.rejected))}
     · driver: ${esc(tele.driver)} · cmd_vel: ${esc((tele.cmd_vel||[]).map(x=>fmt(x,2)).join(", "))}
     ${st.last_error?`· <span class="err">last error: ${esc(st.last_error)}</span>`:""}</div>`;}}
async function tick(){try{const res=await fetch("/api/state",{cache:"no-store"});render(await res.json());}
  catch(e){document.getElementById("clock").textContent="monitor not reachable: "+e;}}
tick();setInterval(tick,500);
</script></body></html>
"""
